"""Identification while the record grows: the ``watch`` loop and its stop rule."""
