"""Compiled (numba) pieces of the built-in models: parameter records and per-chunk kernels.

Recommended import: ``from models.kernels import records`` (pure Python, no numba); the
kernel modules (:mod:`models.kernels.seed`, :mod:`~models.kernels.speed`,
:mod:`~models.kernels.imu`, :mod:`~models.kernels.unicycle`,
:mod:`~models.kernels.range_bearing`, :mod:`~models.kernels.robust`) import numba and are
imported only by the compiled particle filter (:mod:`estimators.compiled`), so importing
:mod:`models` never compiles anything, imports numba or changes the environment.

A model that can run compiled says so itself: a motion model's ``motion_kernel()`` and a
measurement model's ``measurement_kernel()`` (:class:`models.base.CompilableMotion`,
:class:`models.base.CompilableMeasurement`) return its parameters as a typed record of
:mod:`models.kernels.records` (a ``NamedTuple`` of floats, ints and arrays, which numba
passes by value), or ``None`` when this instance has no kernel. :mod:`models.kernels.table`
maps each record type to its jitted functions; :doc:`the compiled-path page
</explanation/compiled>` shows how to add a kernel for a model of your own.

The maths of each model lives twice: once in numpy (the model's ``sample`` and
``log_likelihood``, the reference that every estimator shares) and once in its kernel, which
works on a chunk of particles stored as rows (a structure of arrays) and reads its random
numbers from arrays the engine fills. The two are tested against each other for every model
and every wrapper, fed the same draws (``tests/test_compiled_models.py``).
"""
