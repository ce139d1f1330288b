"""Command line, launcher, recording and plotting tools."""
