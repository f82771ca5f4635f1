/* Test helpers on top of cmocka (Debian 12 ships cmocka 1.1.5: no assert_double_equal). */
#pragma once

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>

/* |a - b| <= tol, with both values in the failure message. */
#define assert_close(a, b, tol)                                                             \
  do {                                                                                      \
    double ns_a_ = (a), ns_b_ = (b), ns_t_ = (tol);                                         \
    if (!(fabs(ns_a_ - ns_b_) <= ns_t_))                                                    \
      fail_msg("%s = %.17g, %s = %.17g, |diff| = %.3e > tol %.3e", #a, ns_a_, #b, ns_b_,    \
               fabs(ns_a_ - ns_b_), ns_t_);                                                 \
  } while (0)

/* Relative: |a - b| <= rtol * |b|. */
#define assert_rel(a, b, rtol)                                                              \
  do {                                                                                      \
    double ns_a_ = (a), ns_b_ = (b), ns_t_ = (rtol);                                        \
    if (!(fabs(ns_a_ - ns_b_) <= ns_t_ * fabs(ns_b_)))                                      \
      fail_msg("%s = %.17g, %s = %.17g, rel diff = %.3e > %.3e", #a, ns_a_, #b, ns_b_,      \
               fabs(ns_a_ - ns_b_) / fabs(ns_b_), ns_t_);                                   \
  } while (0)
