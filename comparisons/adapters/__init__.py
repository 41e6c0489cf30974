"""One adapter per solver: scene -> solver inputs, solver outputs -> the common output files."""
