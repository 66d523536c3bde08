"""Scripted demonstrators and the collection of their demonstrations."""
