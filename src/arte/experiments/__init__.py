"""Studies and demos that assemble the components: the demos, the simulator evaluation, the soak,
the Table III image study (`ocl`), and the sweep engine every study's sweep runs on (`sweep`)."""
