"""The `arte` command line (typer). Thin: parse, call one function, print."""
