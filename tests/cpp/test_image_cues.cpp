// Image cues on synthetic frames built in code.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>

#include "handtrack/image_cues.hpp"

using namespace handtrack;

namespace {

cv::Vec3b bgr_from_ycrcb(int y, int cr, int cb) {
  cv::Mat px(1, 1, CV_8UC3, cv::Scalar(y, cr, cb)), out;
  cv::cvtColor(px, out, cv::COLOR_YCrCb2BGR);
  return out.at<cv::Vec3b>(0, 0);
}

}  // namespace

TEST(ImageCues, RowPrefixSumsCountTheForeground) {
  std::mt19937 rng(1);
  cv::Mat f(17, 29, CV_8U);
  cv::randu(f, 0, 3);  // 0, 1, 2: nonzero counts as foreground
  const Observation obs = Observation::from_maps(cv::Mat::zeros(17, 29, CV_8U), f);
  int64_t total = 0;
  for (int y = 0; y < 17; ++y) {
    int32_t acc = 0;
    EXPECT_EQ(obs.prefix_row(y)[0], 0);
    for (int x = 0; x < 29; ++x) {
      acc += f.at<uint8_t>(y, x) != 0;
      EXPECT_EQ(obs.prefix_row(y)[x + 1], acc);
    }
    total += acc;
  }
  EXPECT_EQ(obs.foreground_count, total);
  cv::Mat expected = f != 0;  // 0 / 255
  expected &= 1;
  EXPECT_EQ(cv::countNonZero(obs.foreground != expected), 0);
}

TEST(ImageCues, EdgesAndOrientationOfARectangle) {
  cv::Mat bgr(120, 160, CV_8UC3, cv::Scalar(30, 30, 30));
  cv::rectangle(bgr, cv::Rect(40, 30, 60, 50), cv::Scalar(220, 220, 220), cv::FILLED);
  const CueConfig config;
  const Observation obs = Observation::from_frame(bgr, cv::Mat::zeros(120, 160, CV_8U), config);
  ASSERT_TRUE(obs.has_orientation);
  const cv::Mat e = obs.edges();
  const cv::Mat th = obs.orientation_rad();
  // The left side (x ≈ 40) is an edge with horizontal gradient (dark -> bright: +x).
  int left = 0;
  for (int x = 37; x <= 42; ++x)
    if (e.at<uint8_t>(55, x)) {
      ++left;
      EXPECT_NEAR(std::cos(th.at<float>(55, x)), 1.0, 1e-3);
    }
  EXPECT_GE(left, 1);
  // The top side (y ≈ 30): vertical gradient, +y.
  int top = 0;
  for (int y = 27; y <= 32; ++y)
    if (e.at<uint8_t>(y, 70)) {
      ++top;
      EXPECT_NEAR(std::sin(th.at<float>(y, 70)), 1.0, 1e-3);
    }
  EXPECT_GE(top, 1);
  // Flat regions have no edges; the padding is zero.
  EXPECT_EQ(cv::countNonZero(e(cv::Rect(50, 40, 40, 30))), 0);
  EXPECT_EQ(cv::countNonZero(e(cv::Rect(110, 90, 40, 20))), 0);
  EXPECT_EQ(cv::countNonZero(obs.edges_padded), cv::countNonZero(e));
  EXPECT_EQ(obs.edges_padded.rows, 120 + 2 * config.search_pad_px);
}

TEST(ImageCues, DefaultSkinModelIsTheCrCbBox) {
  const SkinModel skin;
  const CueConfig config;
  cv::Mat bgr(40, 40, CV_8UC3);
  bgr(cv::Rect(0, 0, 20, 40)).setTo(bgr_from_ycrcb(150, 150, 105));   // inside the box
  bgr(cv::Rect(20, 0, 20, 40)).setTo(bgr_from_ycrcb(150, 110, 160));  // bluish, outside
  const cv::Mat mask = skin.classify(bgr, config);
  EXPECT_EQ(mask.type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(2, 2, 14, 36))), 14 * 36);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(24, 2, 14, 36))), 0);
  double lo, hi;
  cv::minMaxLoc(mask, &lo, &hi);
  EXPECT_EQ(hi, 1.0);
}

TEST(ImageCues, LearnedSkinModelFollowsTheLabels) {
  // "Skin" here is a colour far outside the default box; learning must adopt it.
  cv::Mat bgr(60, 60, CV_8UC3, bgr_from_ycrcb(120, 150, 105));  // box colour = background
  cv::Mat mask = cv::Mat::zeros(60, 60, CV_8U);
  cv::circle(mask, cv::Point(30, 30), 15, cv::Scalar(1), cv::FILLED);
  bgr.setTo(bgr_from_ycrcb(120, 100, 170), mask);
  SkinModel skin;
  CueConfig config;
  config.morph_kernel_px = 0;  // compare pixel by pixel, no clean-up
  EXPECT_LT(cv::countNonZero(skin.classify(bgr, config) & mask), 10);
  skin.learn(bgr, mask);
  const cv::Mat out = skin.classify(bgr, config);
  EXPECT_EQ(cv::countNonZero(out != mask), 0);
  // Round trip through the table.
  const SkinModel copy = SkinModel::from_table(skin.table());
  EXPECT_EQ(cv::countNonZero(copy.classify(bgr, config) != out), 0);
}

TEST(ImageCues, StaticBackgroundFindsTheBlob) {
  std::mt19937 rng(2);
  cv::Mat background(80, 100, CV_8UC3);
  cv::randu(background, 0, 256);
  cv::Mat frame = background.clone();
  cv::Mat truth = cv::Mat::zeros(80, 100, CV_8U);
  cv::circle(truth, cv::Point(50, 40), 12, cv::Scalar(1), cv::FILLED);
  frame.setTo(cv::Scalar(0, 0, 0), truth);
  // Random texture: a few blob pixels may equal the black fill by chance;
  // the closing fills them.
  BackgroundSubtractor sub = BackgroundSubtractor::from_image(background, 30.0);
  const cv::Mat fg = sub.apply(frame, CueConfig());
  const int inter = cv::countNonZero(fg & truth), uni = cv::countNonZero(fg | truth);
  EXPECT_GT(double(inter) / uni, 0.95);
  EXPECT_FALSE(sub.is_mog2());
}

TEST(ImageCues, BadInputThrows) {
  const CueConfig config;
  const cv::Mat gray = cv::Mat::zeros(10, 10, CV_8U);
  EXPECT_THROW(Observation::from_frame(gray, gray, config), std::invalid_argument);
  EXPECT_THROW(Observation::from_frame(cv::Mat(), gray, config), std::invalid_argument);
  const cv::Mat bgr = cv::Mat::zeros(10, 10, CV_8UC3);
  EXPECT_THROW(Observation::from_frame(bgr, cv::Mat::zeros(9, 10, CV_8U), config),
               std::invalid_argument);
  CueConfig bad;
  bad.sobel_aperture = 4;
  EXPECT_THROW(Observation::from_frame(bgr, gray, bad), std::invalid_argument);
  EXPECT_THROW(SkinModel(30), std::invalid_argument);
  EXPECT_THROW(SkinModel::from_table(cv::Mat::zeros(8, 4, CV_32F)), std::invalid_argument);
  cv::Mat theta = cv::Mat::zeros(10, 10, CV_32F);
  cv::Mat edges = cv::Mat::ones(10, 10, CV_8U);
  theta.at<float>(3, 3) = std::nanf("");
  EXPECT_THROW(Observation::from_maps(edges, gray, theta), std::invalid_argument);
}
