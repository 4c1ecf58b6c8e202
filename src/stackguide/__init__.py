"""Stackelberg-Koopman trajectory guidance. Importing the package pins the CPU kernels numpy
and torch will choose (``base.kernels``), before any of its modules loads them."""

from stackguide.base.kernels import pin_cpu_kernels

pin_cpu_kernels()
