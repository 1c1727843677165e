#include "sim/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace sail::sim {
namespace {

const cv::Scalar kBlack(0, 0, 0);
const cv::Scalar kGrey(170, 170, 170);
const cv::Scalar kLight(230, 230, 230);

// One colour per action (BGR), action 0 grey.
cv::Scalar ActionColor(int a) {
  static const cv::Scalar kColors[] = {
      {150, 150, 150}, {40, 40, 220}, {200, 120, 20}, {40, 160, 40}, {0, 140, 255},
      {160, 40, 160},  {120, 120, 0}, {80, 80, 160},  {0, 200, 200}, {200, 0, 100},
  };
  return kColors[static_cast<size_t>(a) % (sizeof kColors / sizeof kColors[0])];
}

StatusOr<std::string> Encode(const cv::Mat& img) {
  std::vector<uchar> buf;
  try {
    if (!cv::imencode(".png", img, buf)) return Status::Internal("PNG encoding failed");
  } catch (const cv::Exception& e) {
    return Status::Internal(std::string("PNG encoding failed: ") + e.what());
  }
  return std::string(buf.begin(), buf.end());
}

void Text(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.45,
          cv::Scalar color = kBlack) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, color, 1, cv::LINE_AA);
}

struct Panel {
  cv::Rect r;
  double lo, hi;
  int Y(double v) const {
    const double f = (std::clamp(v, lo, hi) - lo) / (hi - lo);
    return r.y + r.height - static_cast<int>(std::lround(f * r.height));
  }
};

}  // namespace

StatusOr<std::string> DrawTimelinePng(std::span<const TimelineSample> s, int effectors, int width,
                                      int height) {
  if (width < 320 || height < 240 || width > 8192 || height > 8192) {
    return Status::InvalidArgument("plot size must be within 320x240 .. 8192x8192");
  }
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 150, right = 20, top = 30, bottom = 40;
  const int plot_w = width - left - right;
  const int n_panels = 6;
  const int gap = 12;
  const int ph = (height - top - bottom - gap * (n_panels - 1)) / n_panels;
  const double t0 = s.empty() ? 0 : s.front().seconds;
  const double t1 = s.empty() ? 1 : std::max(s.back().seconds, t0 + 1e-3);
  auto X = [&](double t) { return left + static_cast<int>(std::lround((t - t0) / (t1 - t0) * plot_w)); };

  float max_energy = 1e-6f;
  for (const auto& x : s) max_energy = std::max(max_energy, x.energy);
  const double k = std::max(1, effectors);
  const char* names[n_panels] = {"audio energy", "R-tree action", "P-tree action",
                                 "executed", "confidence", "attention"};
  std::vector<Panel> panels;
  for (int i = 0; i < n_panels; ++i) {
    Panel p{cv::Rect(left, top + i * (ph + gap), plot_w, ph), 0, 1};
    if (i == 0) p.hi = max_energy;
    if (i >= 1 && i <= 3) p.hi = k;
    if (i == 4) { p.lo = -4; p.hi = 0; }  // log10 confidence
    panels.push_back(p);
    cv::rectangle(img, p.r, kGrey, 1);
    Text(img, names[i], {6, p.r.y + p.r.height / 2 + 4});
  }
  // Action panels: integer grid lines.
  for (int i = 1; i <= 3; ++i) {
    for (int a = 1; a <= effectors; ++a) {
      const int y = panels[static_cast<size_t>(i)].Y(a);
      cv::line(img, {left, y}, {left + plot_w, y}, kLight, 1);
      if (effectors <= 8) Text(img, std::to_string(a), {left - 14, y + 4}, 0.35);
    }
  }
  for (int d = -4; d <= 0; ++d) {
    const int y = panels[4].Y(d);
    cv::line(img, {left, y}, {left + plot_w, y}, kLight, 1);
    Text(img, "1e" + std::to_string(d), {left - 36, y + 4}, 0.35);
  }
  Text(img, "audio", {left - 44, panels[5].Y(0) + 4}, 0.35);
  Text(img, "action", {left - 48, panels[5].Y(1) + 4}, 0.35);

  for (size_t i = 0; i < s.size(); ++i) {
    const auto& x = s[i];
    const int xa = X(x.seconds);
    const int xb = i + 1 < s.size() ? X(s[i + 1].seconds) : xa + 1;
    // Energy: a filled column.
    cv::line(img, {xa, panels[0].Y(0)}, {xa, panels[0].Y(x.energy)}, {120, 80, 0}, 1);
    auto step = [&](const Panel& p, int action, cv::Scalar c, int thick) {
      if (action <= 0) return;
      const int y = p.Y(action);
      cv::line(img, {xa, y}, {std::max(xa, xb), y}, c, thick);
    };
    step(panels[1], x.r_action, ActionColor(x.r_action), 3);
    step(panels[2], x.p_action, ActionColor(x.p_action), 3);
    step(panels[3], x.executed, ActionColor(x.executed), 3);
    if (x.imposed > 0) {
      const int y = panels[3].Y(x.imposed);
      cv::line(img, {xa, y + 5}, {std::max(xa, xb), y + 5}, kBlack, 1);  // the teacher's hand
    }
    if (x.gated && x.r_action > 0) {
      cv::circle(img, {xa, panels[3].r.y + 4}, 2, {0, 0, 200}, cv::FILLED);
    }
    auto logc = [](double c) { return std::log10(std::max(c, 1e-4)); };
    if (i + 1 < s.size()) {
      const auto& y = s[i + 1];
      cv::line(img, {xa, panels[4].Y(logc(x.r_confidence))}, {xb, panels[4].Y(logc(y.r_confidence))},
               {40, 40, 220}, 1, cv::LINE_AA);
      cv::line(img, {xa, panels[4].Y(logc(x.p_confidence))}, {xb, panels[4].Y(logc(y.p_confidence))},
               {200, 120, 20}, 1, cv::LINE_AA);
      cv::line(img, {xa, panels[5].Y(x.attention)}, {xb, panels[5].Y(y.attention)}, {60, 60, 60}, 1);
    }
    if (x.reward != 0) {
      const int y = panels[5].Y(0.5);
      cv::circle(img, {xa, y}, 4, x.reward > 0 ? cv::Scalar(0, 170, 0) : cv::Scalar(0, 0, 220),
                 cv::FILLED);
    }
  }
  Text(img, "R-tree", {left + plot_w - 150, panels[4].r.y + 14}, 0.4, {40, 40, 220});
  Text(img, "P-tree", {left + plot_w - 80, panels[4].r.y + 14}, 0.4, {200, 120, 20});
  // Time axis.
  const int ybase = height - bottom + 16;
  const double span = t1 - t0;
  const double tick_every = span > 120 ? 20 : span > 40 ? 5 : span > 10 ? 2 : span > 3 ? 0.5 : 0.1;
  for (double t = std::ceil(t0 / tick_every) * tick_every; t <= t1 + 1e-9; t += tick_every) {
    const int x = X(t);
    cv::line(img, {x, ybase - 16}, {x, ybase - 10}, kBlack, 1);
    char buf[32];
    std::snprintf(buf, sizeof buf, tick_every < 1 ? "%.1f" : "%.0f", t);
    Text(img, buf, {x - 10, ybase + 4}, 0.35);
  }
  Text(img, "time (s)", {left + plot_w / 2 - 20, height - 6}, 0.4);
  char title[96];
  std::snprintf(title, sizeof title, "sail timeline: %zu ticks, %.1f s", s.size(), s.empty() ? 0.0 : span);
  Text(img, title, {left, 20}, 0.5);
  return Encode(img);
}

StatusOr<std::string> DrawArmPng(const Arm& arm, std::span<const TipSample> traj, int width, int height) {
  if (width < 200 || height < 200 || width > 8192 || height > 8192) {
    return Status::InvalidArgument("arm picture size must be within 200x200 .. 8192x8192");
  }
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const ArmConfig& c = arm.config();
  const double reach = c.links[0] + c.links[1] + c.links[2];
  // World window: the half plane above the base, with margins.
  const double wx0 = c.base.x - reach * 0.75, wx1 = c.base.x + reach * 0.95;
  const double wy0 = c.base.y - 0.1, wy1 = c.base.y + reach * 1.05;
  const double scale = std::min((width - 40) / (wx1 - wx0), (height - 60) / (wy1 - wy0));
  auto P = [&](Point p) {
    return cv::Point(20 + static_cast<int>(std::lround((p.x - wx0) * scale)),
                     height - 20 - static_cast<int>(std::lround((p.y - wy0) * scale)));
  };
  // The ideal petals, thin and light.
  for (int a = 1; a <= c.effectors; ++a) {
    cv::Point prev = P(arm.PetalPoint(a, 0));
    for (int i = 1; i <= 64; ++i) {
      cv::Point cur = P(arm.PetalPoint(a, i / 64.0));
      cv::line(img, prev, cur, kLight, 2, cv::LINE_AA);
      prev = cur;
    }
    const Point tipp = arm.PetalPoint(a, 0.5);
    Text(img, std::to_string(a), P(tipp) + cv::Point(4, -4), 0.45, ActionColor(a));
  }
  // The executed trajectory, coloured by action.
  for (size_t i = 1; i < traj.size(); ++i) {
    const int a = traj[i].action;
    cv::line(img, P(traj[i - 1].tip), P(traj[i].tip), a > 0 ? ActionColor(a) : kGrey, a > 0 ? 2 : 1,
             cv::LINE_AA);
  }
  // The arm now.
  const auto j = arm.JointPositions();
  for (size_t i = 0; i < 3; ++i) cv::line(img, P(j[i]), P(j[i + 1]), {60, 60, 60}, 4, cv::LINE_AA);
  for (size_t i = 0; i < 4; ++i) cv::circle(img, P(j[i]), 5, kBlack, cv::FILLED);
  cv::rectangle(img, P(c.base) + cv::Point(-18, 0), P(c.base) + cv::Point(18, 10), kBlack, cv::FILLED);
  char title[96];
  std::snprintf(title, sizeof title, "sail arm: gripper tip, last %zu ticks", traj.size());
  Text(img, title, {12, 22}, 0.55);
  return Encode(img);
}

}  // namespace sail::sim
