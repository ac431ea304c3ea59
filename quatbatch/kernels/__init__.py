"""Numba kernels by domain. Nothing here is compiled until first called."""
