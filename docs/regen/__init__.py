"""The parts of docs/regenerate.py: the engine, and the blocks of each document."""
