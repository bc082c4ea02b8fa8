"""The toolkit's version, in a leaf module: the package and its modules import it from here, so
``llmrg_data/__init__.py`` (which imports :mod:`llmrg_data.api`) is imported by none of them."""

__version__ = "0.1.0"
