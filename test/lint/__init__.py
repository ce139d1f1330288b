"""The linters: flake8, pep257, the import floors, dead code, declared dependencies."""
