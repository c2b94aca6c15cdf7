"""The real NEXTAGE cell: its devices built from config, the start-up checks, and a rehearsal on doubles."""
