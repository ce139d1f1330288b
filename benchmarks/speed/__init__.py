"""How fast the node set, the batch engine, the bag commands and the command line run."""
