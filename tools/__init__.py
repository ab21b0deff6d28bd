"""The typed tool API (find, segment, classify_*, track, project_to_3d) and its backends. Arrives with the tool-API issue."""
