"""Test oracles: second implementations of the physics, kept only to check the product's.

numba_surface and numba_contact: the numba contact kernel the C kernel was ported from (the C
kernel is tested against it); numba_sledge: the numba helpers the sledge model moved segment
states and forces with before they were numpy; mp_contact: the contact model in high precision
(mpmath or gmpy2, 40 digits), the reference of the accuracy test (tests/test_accuracy.py). They
need numba, mpmath and gmpy2 (the ``test`` extra); nothing in ski_fmu, fmu_src or harness imports
them, except ``ski-fmu bench contact`` (see numba_contact).
"""
