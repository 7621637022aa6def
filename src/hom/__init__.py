"""hom: relative contact velocity-controlled hand-object mechanism (HOM) for tool manipulation."""

__version__ = "0.1.0"
