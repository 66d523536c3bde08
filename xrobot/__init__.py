"""xrobot: zero-shot cross-robot policy transfer by latent representation alignment."""

__version__ = "0.1.0"

__all__ = ["__version__"]
