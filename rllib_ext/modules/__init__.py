"""RLModules of coopmarl."""
