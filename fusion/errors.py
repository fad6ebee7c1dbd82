"""Errors raised by the fusion library; every one names the offending field."""


class FusionInputError(ValueError):
    """An operator input or scenario layer is invalid. The message starts with the field path."""
