/* Fast twin of kernels/membrane_hh.c: the same body (membrane_hh_body.h), compiled with
 * -ffast-math -fno-finite-math-only (Makefile rule for *_fast.c; NaN checks stay valid), so
 * the loop vectorises with glibc's libmvec exp/pow (AVX-512 _ZGVeN8v_exp here). Tested
 * against the strict kernel in tests/test_membrane.c.
 *
 * glibc's <bits/math-vector.h> declares the SIMD variants only when __FAST_MATH__ is defined,
 * and gcc drops that macro under -fno-finite-math-only, so they are declared here (x86-64
 * libmvec has exp and pow since glibc 2.22). An inline polynomial exp was tried instead:
 * no faster in this kernel (the exps are arithmetic-bound either way), so libmvec it is. */
#include <math.h>

#if defined(__x86_64__) && defined(__GLIBC__) && defined(_OPENMP) && !defined(__FAST_MATH__)
#pragma omp declare simd notinbranch
extern double exp(double);
#pragma omp declare simd notinbranch
extern double pow(double, double);
#endif

#define MHH_SUFFIX _fast
#define MHH_BLOCK 16 /* two AVX-512 vectors of doubles */
#include "membrane_hh_body.h"
