"""Versioned prompt templates (NAME.vN.txt), read by methods.prompting."""
