"""Developer tooling shared by tests/, docs/ and bench/; not part of the library."""
