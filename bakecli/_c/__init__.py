"""bakecli._c: C sources compiled into bakecli (see README.md here); `build` builds them."""
