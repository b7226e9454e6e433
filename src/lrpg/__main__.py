from lrpg.cli import entry

entry()
