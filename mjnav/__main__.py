from mjnav.cli import entry

entry()
