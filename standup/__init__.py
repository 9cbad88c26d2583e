"""The ``standup`` command: the whole pipeline, stage by stage (see ``standup --help``)."""
__version__ = "0.1.0"
