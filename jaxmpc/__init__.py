"""jaxmpc: data-driven economic NMPC by cost-function identification (Alamir), in JAX."""
__version__ = "0.1.0"
