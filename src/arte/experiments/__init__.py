"""Studies and demos that assemble the components: the mapping demo now, the paper's studies later."""
