"""Readers and writers of the file formats of the ecosystem (MobileSim maps, CARMEN logs)."""
