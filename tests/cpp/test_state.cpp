#include <gtest/gtest.h>

#include "handtrack/state.hpp"

using namespace handtrack;

TEST(State, LimitsAreOrderedAndNamesUnique) {
  for (int i = 0; i < kStateDim; ++i) EXPECT_LT(dof_lower()[i], dof_upper()[i]) << dof_names()[i];
  for (int i = 0; i < kStateDim; ++i)
    for (int j = i + 1; j < kStateDim; ++j) EXPECT_NE(dof_names()[i], dof_names()[j]);
}
