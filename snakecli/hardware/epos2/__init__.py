"""The maxon EPOS2 layer: objects, units, PVT records, CiA-402, configuration, drive."""
