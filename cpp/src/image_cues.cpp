#include "handtrack/image_cues.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>
#include <string>

#include "handtrack/error.hpp"
#include "handtrack/samples.hpp"

namespace handtrack {
namespace {

std::string size_str(const cv::Mat& m) {
  return "(" + std::to_string(m.rows) + ", " + std::to_string(m.cols) +
         (m.channels() > 1 ? ", " + std::to_string(m.channels()) : "") + ")";
}

std::string type_str(const cv::Mat& m) {
  return "depth " + std::to_string(m.depth()) + " with " + std::to_string(m.channels()) +
         " channel(s)";
}

void require_bgr(const cv::Mat& bgr, const std::string& name) {
  require(!bgr.empty(), name, "a non-empty image", "an empty one");
  require(bgr.type() == CV_8UC3, name, "a uint8 image with 3 channels (BGR)", type_str(bgr));
}

void require_mask(const cv::Mat& mask, const std::string& name, const cv::Mat& like) {
  require(!mask.empty(), name, "a non-empty mask", "an empty one");
  require(mask.type() == CV_8UC1, name, "a uint8 single-channel mask", type_str(mask));
  if (!like.empty())
    require(mask.rows == like.rows && mask.cols == like.cols, name,
            "the image size (" + std::to_string(like.rows) + ", " + std::to_string(like.cols) + ")",
            size_str(mask));
}

cv::Mat to_01(const cv::Mat& mask) {
  cv::Mat out;
  cv::compare(mask, 0, out, cv::CMP_NE);  // 0 / 255
  out &= 1;
  return out;
}

// The skin model's arithmetic is written out in double rather than left to
// OpenCV's CV_32F kernels (cv::log, cv::GaussianBlur, matrix expressions):
// those differ in the last bits with the SIMD level OpenCV picks for the CPU
// (OPENCV_CPU_DISABLE=AVX2 changed the table), and the table, hence the masks
// and the track, should be the same on every machine. 1,024 bins cost nothing
// either way.

// m / sum(m), summed in row order (m CV_32F, all zero stays zero).
cv::Mat scaled_to_sum_1(const cv::Mat& m) {
  double total = 0;
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) total += m.at<float>(r, c);
  cv::Mat out(m.size(), CV_32F);
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c)
      out.at<float>(r, c) = total > 0 ? float(m.at<float>(r, c) / total) : 0.0f;
  return out;
}

// w a + (1 - w) b, element by element (CV_32F).
cv::Mat mixed(double w, const cv::Mat& a, const cv::Mat& b) {
  cv::Mat out(a.size(), CV_32F);
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c)
      out.at<float>(r, c) = float(w * a.at<float>(r, c) + (1.0 - w) * b.at<float>(r, c));
  return out;
}

// Default skin prior: uniform over the bins whose centre lies in the classic
// CrCb box, with a small floor elsewhere so the log stays finite.
cv::Mat box_prior(int bins) {
  constexpr double kFloor = 1e-3;  // relative to an in-box bin
  const double width = 256.0 / bins;
  cv::Mat prior(bins, bins, CV_32F);
  for (int r = 0; r < bins; ++r)
    for (int c = 0; c < bins; ++c) {
      const double cr = (r + 0.5) * width, cb = (c + 0.5) * width;
      const bool in_box = cr >= 133 && cr <= 173 && cb >= 77 && cb <= 127;
      prior.at<float>(r, c) = float(in_box ? 1.0 : kFloor);
    }
  return scaled_to_sum_1(prior);
}

cv::Mat uniform_prior(int bins) {
  return cv::Mat(bins, bins, CV_32F, cv::Scalar(1.0 / (double(bins) * bins)));
}

// Both priors are positive, so both logs are finite.
cv::Mat llr_from(const cv::Mat& p_skin, const cv::Mat& p_bg) {
  cv::Mat llr(p_skin.size(), CV_32F);
  for (int r = 0; r < llr.rows; ++r)
    for (int c = 0; c < llr.cols; ++c) {
      const double v =
          std::log(double(p_skin.at<float>(r, c))) - std::log(double(p_bg.at<float>(r, c)));
      llr.at<float>(r, c) = float(std::clamp(v, -30.0, 30.0));
    }
  return llr;
}

// Separable Gaussian over the bins, border replicated: what
// cv::GaussianBlur(hist, Size(0, 0), sigma, sigma, BORDER_REPLICATE) computes
// for CV_32F (the same kernel width rule and kernel), accumulated in double.
cv::Mat blur_bins(const cv::Mat& hist, double sigma) {
  const int ksize = cvRound(sigma * 4 * 2 + 1) | 1;
  const cv::Mat kernel = cv::getGaussianKernel(ksize, sigma, CV_64F);
  const int half = ksize / 2, rows = hist.rows, cols = hist.cols;
  cv::Mat tmp(rows, cols, CV_64F), out(rows, cols, CV_32F);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      double acc = 0;
      for (int i = 0; i < ksize; ++i)
        acc += kernel.at<double>(i) * hist.at<float>(r, std::clamp(c + i - half, 0, cols - 1));
      tmp.at<double>(r, c) = acc;
    }
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      double acc = 0;
      for (int i = 0; i < ksize; ++i)
        acc += kernel.at<double>(i) * tmp.at<double>(std::clamp(r + i - half, 0, rows - 1), c);
      out.at<float>(r, c) = float(acc);
    }
  return out;
}

// Chroma histogram of the masked pixels of a YCrCb image, normalised to sum 1
// (all zero if no pixel is selected).
cv::Mat chroma_hist(const cv::Mat& ycrcb, const cv::Mat& select, int bins, double smoothing) {
  const int channels[] = {1, 2};
  const int sizes[] = {bins, bins};
  const float range[] = {0.f, 256.f};
  const float* ranges[] = {range, range};
  cv::Mat hist;
  cv::calcHist(&ycrcb, 1, channels, select, hist, 2, sizes, ranges);
  if (smoothing > 0) hist = blur_bins(hist, smoothing);
  return scaled_to_sum_1(hist);
}

cv::Mat make_padded(const cv::Mat& src, int pad, int type) {
  cv::Mat padded(src.rows + 2 * pad, src.cols + 2 * pad, type, cv::Scalar::all(0));
  return padded;
}

void fill_prefix(Observation& obs) {
  const int w = obs.width;
  obs.row_prefix.assign(size_t(obs.height) * (w + 1), 0);
  int64_t total = 0;
  for (int y = 0; y < obs.height; ++y) {
    const uint8_t* row = obs.foreground.ptr<uint8_t>(y);
    int32_t* pre = obs.row_prefix.data() + size_t(y) * (w + 1);
    int32_t acc = 0;
    for (int x = 0; x < w; ++x) {
      acc += row[x];
      pre[x + 1] = acc;
    }
    total += acc;
  }
  obs.foreground_count = total;
}

Observation start(int width, int height, int pad_px, const cv::Mat& foreground) {
  Observation obs;
  obs.width = width;
  obs.height = height;
  obs.pad_px = pad_px;
  obs.edges_padded = make_padded(foreground, pad_px, CV_8UC1);
  obs.grad_unit_padded = make_padded(foreground, pad_px, CV_32FC2);
  obs.foreground = to_01(foreground);
  fill_prefix(obs);
  obs.id = obs.edges_id = new_instance_id();
  return obs;
}

cv::Rect inner(const Observation& obs) {
  return cv::Rect(obs.pad_px, obs.pad_px, obs.width, obs.height);
}

}  // namespace

void validate(const CueConfig& c) {
  require(std::isfinite(c.blur_sigma_px) && c.blur_sigma_px >= 0, "blur_sigma_px", ">= 0",
          std::to_string(c.blur_sigma_px));
  require(std::isfinite(c.canny_low) && c.canny_low >= 0, "canny_low", ">= 0",
          std::to_string(c.canny_low));
  require(std::isfinite(c.canny_high) && c.canny_high >= c.canny_low, "canny_high", ">= canny_low",
          std::to_string(c.canny_high));
  require(c.sobel_aperture == 3 || c.sobel_aperture == 5 || c.sobel_aperture == 7, "sobel_aperture",
          "3, 5 or 7", std::to_string(c.sobel_aperture));
  require(c.morph_kernel_px >= 0, "morph_kernel_px", ">= 0", std::to_string(c.morph_kernel_px));
  require(c.morph_open_iterations >= 0, "morph_open_iterations", ">= 0",
          std::to_string(c.morph_open_iterations));
  require(c.morph_close_iterations >= 0, "morph_close_iterations", ">= 0",
          std::to_string(c.morph_close_iterations));
  require(std::isfinite(c.skin_threshold_llr), "skin_threshold_llr", "a finite value",
          std::to_string(c.skin_threshold_llr));
  require(c.search_pad_px >= 0 && c.search_pad_px <= 1024, "search_pad_px", "in [0, 1024]",
          std::to_string(c.search_pad_px));
}

void clean_mask(cv::Mat& mask01, const CueConfig& config) {
  if (config.morph_kernel_px <= 0) return;
  const cv::Mat kernel = cv::getStructuringElement(
      cv::MORPH_ELLIPSE, cv::Size(config.morph_kernel_px, config.morph_kernel_px));
  if (config.morph_open_iterations > 0)
    cv::morphologyEx(mask01, mask01, cv::MORPH_OPEN, kernel, cv::Point(-1, -1),
                     config.morph_open_iterations);
  if (config.morph_close_iterations > 0)
    cv::morphologyEx(mask01, mask01, cv::MORPH_CLOSE, kernel, cv::Point(-1, -1),
                     config.morph_close_iterations);
}

// ---- SkinModel ----

SkinModel::SkinModel(int bins) {
  require(bins >= 2 && bins <= 256 && 256 % bins == 0, "bins", "a divisor of 256 in [2, 256]",
          std::to_string(bins));
  llr_ = llr_from(box_prior(bins), uniform_prior(bins));
}

SkinModel SkinModel::from_table(const cv::Mat& llr_table) {
  require(!llr_table.empty() && llr_table.type() == CV_32FC1, "table",
          "a float32 (bins, bins) array", type_str(llr_table));
  const int bins = llr_table.rows;
  require(llr_table.cols == bins && bins >= 2 && 256 % bins == 0, "table",
          "a square (bins, bins) array with bins dividing 256", size_str(llr_table));
  require(cv::checkRange(llr_table), "table", "finite values", "NaN or inf");
  SkinModel model(bins);
  llr_table.copyTo(model.llr_);
  return model;
}

void SkinModel::learn(const cv::Mat& bgr, const cv::Mat& mask, const cv::Mat& valid,
                      double smoothing_bins, double prior_weight) {
  require_bgr(bgr, "bgr");
  require_mask(mask, "mask", bgr);
  if (!valid.empty()) require_mask(valid, "valid", bgr);
  // Wider than any histogram is meaningless (and its kernel would not fit in memory).
  require(std::isfinite(smoothing_bins) && smoothing_bins >= 0 && smoothing_bins <= 256,
          "smoothing_bins", "in [0, 256]", std::to_string(smoothing_bins));
  require(prior_weight > 0 && prior_weight <= 1, "prior_weight", "in (0, 1]",
          std::to_string(prior_weight));
  cv::Mat ycrcb;
  cv::cvtColor(bgr, ycrcb, cv::COLOR_BGR2YCrCb);
  cv::Mat skin = mask != 0, bg = mask == 0;
  if (!valid.empty()) {
    skin &= (valid != 0);
    bg &= (valid != 0);
  }
  const int n = bins();
  const cv::Mat h_skin = chroma_hist(ycrcb, skin, n, smoothing_bins);
  const cv::Mat h_bg = chroma_hist(ycrcb, bg, n, smoothing_bins);
  // An empty class keeps its prior alone (its histogram is all zero).
  const double ws = cv::countNonZero(skin) > 0 ? 1.0 - prior_weight : 0.0;
  const double wb = cv::countNonZero(bg) > 0 ? 1.0 - prior_weight : 0.0;
  const cv::Mat p_skin = mixed(ws, h_skin, box_prior(n));
  const cv::Mat p_bg = mixed(wb, h_bg, uniform_prior(n));
  llr_ = llr_from(p_skin, p_bg);
}

cv::Mat SkinModel::log_likelihood_ratio(const cv::Mat& bgr) const {
  require_bgr(bgr, "bgr");
  cv::Mat ycrcb;
  cv::cvtColor(bgr, ycrcb, cv::COLOR_BGR2YCrCb);
  const int shift = int(std::lround(std::log2(256 / bins())));
  cv::Mat out(bgr.rows, bgr.cols, CV_32F);
  for (int y = 0; y < bgr.rows; ++y) {
    const cv::Vec3b* in = ycrcb.ptr<cv::Vec3b>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < bgr.cols; ++x) o[x] = llr_.at<float>(in[x][1] >> shift, in[x][2] >> shift);
  }
  return out;
}

cv::Mat SkinModel::classify(const cv::Mat& bgr, const CueConfig& config) const {
  require_bgr(bgr, "bgr");
  validate(config);
  cv::Mat ycrcb;
  cv::cvtColor(bgr, ycrcb, cv::COLOR_BGR2YCrCb);
  // Back-project a 0/1 decision table: the output is the 0/1 mask directly.
  cv::Mat decision;
  cv::compare(llr_, config.skin_threshold_llr, decision, cv::CMP_GT);
  decision.convertTo(decision, CV_32F, 1.0 / 255.0);
  const int channels[] = {1, 2};
  const float range[] = {0.f, 256.f};
  const float* ranges[] = {range, range};
  cv::Mat mask;
  cv::calcBackProject(&ycrcb, 1, channels, decision, mask, ranges, 1.0, true);
  clean_mask(mask, config);
  return mask;
}

// ---- BackgroundSubtractor ----

BackgroundSubtractor BackgroundSubtractor::from_image(const cv::Mat& background_bgr,
                                                      double threshold) {
  require_bgr(background_bgr, "background");
  require(std::isfinite(threshold) && threshold >= 0, "threshold", ">= 0",
          std::to_string(threshold));
  BackgroundSubtractor s;
  background_bgr.copyTo(s.background_);
  s.threshold_ = threshold;
  return s;
}

BackgroundSubtractor BackgroundSubtractor::mog2(int history, double var_threshold,
                                                bool detect_shadows, double learning_rate) {
  require(history >= 1, "history", ">= 1", std::to_string(history));
  require(std::isfinite(var_threshold) && var_threshold > 0, "var_threshold", "> 0",
          std::to_string(var_threshold));
  require(std::isfinite(learning_rate) && learning_rate <= 1, "learning_rate",
          "<= 1 (negative: automatic)", std::to_string(learning_rate));
  BackgroundSubtractor s;
  s.mog2_ = cv::createBackgroundSubtractorMOG2(history, var_threshold, detect_shadows);
  s.learning_rate_ = learning_rate;
  return s;
}

cv::Mat BackgroundSubtractor::apply(const cv::Mat& bgr, const CueConfig& config) {
  require_bgr(bgr, "bgr");
  validate(config);
  cv::Mat mask;
  if (mog2_) {
    cv::Mat raw;
    mog2_->apply(bgr, raw, learning_rate_);
    cv::compare(raw, 255, mask, cv::CMP_EQ);  // 127 = shadow, counted as background
  } else {
    require(bgr.size() == background_.size(), "bgr",
            "the background's size " + size_str(background_), size_str(bgr));
    cv::Mat diff;
    cv::absdiff(bgr, background_, diff);
    cv::Mat channel_max = diff.reshape(1, int(diff.total()));
    cv::reduce(channel_max, channel_max, 1, cv::REDUCE_MAX);
    mask = channel_max.reshape(1, bgr.rows) > threshold_;
  }
  mask &= 1;
  clean_mask(mask, config);
  return mask;
}

// ---- Observation ----

Observation Observation::from_frame(const cv::Mat& bgr, const cv::Mat& foreground,
                                    const CueConfig& config) {
  require_bgr(bgr, "bgr");
  require_mask(foreground, "foreground", bgr);
  validate(config);
  Observation obs = start(bgr.cols, bgr.rows, config.search_pad_px, foreground);

  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  if (config.blur_sigma_px > 0)
    cv::GaussianBlur(gray, gray, cv::Size(0, 0), config.blur_sigma_px, config.blur_sigma_px,
                     cv::BORDER_REPLICATE);
  cv::Mat gx, gy, canny;
  cv::Sobel(gray, gx, CV_16S, 1, 0, config.sobel_aperture, 1, 0, cv::BORDER_REPLICATE);
  cv::Sobel(gray, gy, CV_16S, 0, 1, config.sobel_aperture, 1, 0, cv::BORDER_REPLICATE);
  cv::Canny(gx, gy, canny, config.canny_low, config.canny_high, config.canny_l2);

  cv::Mat edges = obs.edges_padded(inner(obs));
  cv::Mat grad = obs.grad_unit_padded(inner(obs));
  for (int y = 0; y < obs.height; ++y) {
    const uint8_t* c = canny.ptr<uint8_t>(y);
    const int16_t* dx = gx.ptr<int16_t>(y);
    const int16_t* dy = gy.ptr<int16_t>(y);
    uint8_t* e = edges.ptr<uint8_t>(y);
    cv::Vec2f* g = grad.ptr<cv::Vec2f>(y);
    for (int x = 0; x < obs.width; ++x) {
      if (!c[x]) continue;
      e[x] = 1;
      const float norm = std::hypot(float(dx[x]), float(dy[x]));
      if (norm > 0) g[x] = cv::Vec2f(dx[x] / norm, dy[x] / norm);
    }
  }
  obs.has_orientation = true;
  return obs;
}

Observation Observation::from_frame(const cv::Mat& bgr, const SkinModel& skin,
                                    const CueConfig& config) {
  return from_frame(bgr, skin.classify(bgr, config), config);
}

Observation Observation::from_maps(const cv::Mat& edges, const cv::Mat& foreground,
                                   const cv::Mat& orientation_rad, int pad_px) {
  require_mask(edges, "edges", cv::Mat());
  require_mask(foreground, "foreground", edges);
  require(pad_px >= 0 && pad_px <= 1024, "pad_px", "in [0, 1024]", std::to_string(pad_px));
  if (!orientation_rad.empty()) {
    require(orientation_rad.type() == CV_32FC1, "orientation", "a float32 single-channel array",
            type_str(orientation_rad));
    require(orientation_rad.size() == edges.size(), "orientation",
            "the edge map's size " + size_str(edges), size_str(orientation_rad));
  }
  Observation obs = start(edges.cols, edges.rows, pad_px, foreground);
  cv::Mat e = obs.edges_padded(inner(obs));
  to_01(edges).copyTo(e);
  if (!orientation_rad.empty()) {
    cv::Mat grad = obs.grad_unit_padded(inner(obs));
    for (int y = 0; y < obs.height; ++y) {
      const uint8_t* er = e.ptr<uint8_t>(y);
      const float* th = orientation_rad.ptr<float>(y);
      cv::Vec2f* g = grad.ptr<cv::Vec2f>(y);
      for (int x = 0; x < obs.width; ++x) {
        if (!er[x]) continue;
        require(std::isfinite(th[x]), "orientation", "finite values at edge pixels", "NaN or inf");
        g[x] = cv::Vec2f(std::cos(th[x]), std::sin(th[x]));
      }
    }
    obs.has_orientation = true;
  }
  return obs;
}

Observation Observation::with_foreground(const cv::Mat& fg) const {
  require_mask(fg, "foreground", edges());
  Observation obs = *this;  // cv::Mat and shared_ptr copies share the maps and the tables
  obs.foreground = to_01(fg);
  fill_prefix(obs);
  obs.reference_area_px = 0.0;
  obs.id = new_instance_id();  // edges_id stays: the same edges
  return obs;
}

cv::Mat Observation::edges() const { return edges_padded(inner(*this)); }

cv::Mat Observation::orientation_rad() const {
  cv::Mat out(height, width, CV_32F, cv::Scalar(0));
  const cv::Mat grad = grad_unit_padded(inner(*this));
  const cv::Mat e = edges();
  for (int y = 0; y < height; ++y) {
    const cv::Vec2f* g = grad.ptr<cv::Vec2f>(y);
    const uint8_t* er = e.ptr<uint8_t>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < width; ++x)
      if (er[x]) o[x] = std::atan2(g[x][1], g[x][0]);
  }
  return out;
}

}  // namespace handtrack
