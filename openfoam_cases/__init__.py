"""Generated OpenFOAM interFoam (VOF, water + air) dam-break cases: write (`case`), run (`runner`) and read back
(`reader`); `config` holds the settings. Import the module you need: this package imports nothing itself, so
that reading a scene's `[openfoam]` settings does not load foamlib."""
