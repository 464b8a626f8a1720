// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// ParaView .pvd collection of a time series of .vtu files, resumable after a restart.

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/vtu_writer.hpp"

namespace coneflow {

/// One entry of a .pvd collection: the output time [s] and the data file, relative to the
/// .pvd file's directory (as ParaView resolves it).
struct PvdEntry {
  double time = 0;  ///< its time [s]
  std::string file;  ///< the VTU file, relative to the .pvd
};

/// A .pvd time series. Every add() rewrites the whole .pvd atomically, so after a crash the
/// file lists exactly the steps written so far. Constructed with resume = true on an existing
/// .pvd, it reads the entries back, so a restarted run appends to the same series.
class PvdWriter {
 public:
  /// Opens the series at `path`. With resume and an existing file, reads its `<DataSet>` entries
  /// (throws Error naming the path and the entry if one is malformed); otherwise starts empty
  /// (nothing is written until the first add()). Either way it first removes the temporary files
  /// a killed run left in the series' directory (remove_stale_temporaries): a series is where a
  /// run's output starts.
  explicit PvdWriter(std::string path, bool resume = true) : path_(std::move(path)) {
    std::string directory = std::filesystem::path(path_).parent_path().string();
    remove_stale_temporaries(directory.empty() ? "." : directory);
    if (!resume) return;
    std::ifstream in(path_);
    if (!in) return;
    std::stringstream buffer;
    buffer << in.rdbuf();
    parse(buffer.str());
  }

  /// Appends (time, file) and rewrites the .pvd. Times must be finite and strictly increasing
  /// (call truncate_after() first when restarting from an earlier time); throws Error otherwise.
  void add(double time, const std::string& file) {
    if (!std::isfinite(time)) detail::throw_invalid("PVD timestep", time, "finite");
    if (!entries_.empty() && !(time > entries_.back().time))
      throw Error(detail::concat("PVD timestep ", time, " for '", file,
                                 "' is not after the last one (", entries_.back().time,
                                 "); call truncate_after() when restarting"));
    if (file.empty()) detail::throw_invalid("PVD file name", "\"\"", "non-empty");
    entries_.push_back({time, file});
    write();
  }

  /// Drops the entries with time > `time` (a run restarted from a checkpoint at `time` will
  /// write them again) and rewrites the .pvd if anything was dropped.
  void truncate_after(double time) {
    const std::size_t before = entries_.size();
    while (!entries_.empty() && entries_.back().time > time) entries_.pop_back();
    if (entries_.size() != before) write();
  }

  const std::vector<PvdEntry>& entries() const { return entries_; }  ///< the series so far
  const std::string& path() const { return path_; }  ///< of the .pvd file

 private:
  void write() const {
    write_file_atomically(path_, [this](std::ostream& out) {
      out.precision(std::numeric_limits<double>::max_digits10);
      out << "<?xml version=\"1.0\"?>\n"
          << "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
          << "  <Collection>\n";
      for (const PvdEntry& e : entries_)
        out << "    <DataSet timestep=\"" << e.time << "\" group=\"\" part=\"0\" file=\""
            << detail::xml_escape(e.file) << "\"/>\n";
      out << "  </Collection>\n</VTKFile>\n";
    });
  }

  static std::string unescape(const std::string& s) {
    std::string out;
    for (std::size_t i = 0; i < s.size(); ++i) {
      if (s[i] != '&') {
        out += s[i];
        continue;
      }
      static const char* names[5][2] = {
          {"&amp;", "&"}, {"&lt;", "<"}, {"&gt;", ">"}, {"&quot;", "\""}, {"&apos;", "'"}};
      bool done = false;
      for (const auto& n : names)
        if (s.compare(i, std::strlen(n[0]), n[0]) == 0) {
          out += n[1];
          i += std::strlen(n[0]) - 1;
          done = true;
          break;
        }
      if (!done) out += '&';
    }
    return out;
  }

  // Value of attribute `name` inside one tag's text; false if absent.
  static bool attribute(const std::string& tag, const std::string& name, std::string& value) {
    std::size_t pos = 0;
    while ((pos = tag.find(name, pos)) != std::string::npos) {
      const bool starts = pos > 0 && (tag[pos - 1] == ' ' || tag[pos - 1] == '\t' || tag[pos - 1] == '\n');
      std::size_t q = pos + name.size();
      while (q < tag.size() && tag[q] == ' ') ++q;
      if (starts && q < tag.size() && tag[q] == '=') {
        ++q;
        while (q < tag.size() && tag[q] == ' ') ++q;
        if (q >= tag.size() || (tag[q] != '"' && tag[q] != '\'')) return false;
        const char quote = tag[q];
        const std::size_t end = tag.find(quote, q + 1);
        if (end == std::string::npos) return false;
        value = unescape(tag.substr(q + 1, end - q - 1));
        return true;
      }
      pos += name.size();
    }
    return false;
  }

  void parse(const std::string& text) {
    if (text.find("<VTKFile") == std::string::npos || text.find("Collection") == std::string::npos)
      throw Error(detail::concat("'", path_, "' is not a ParaView .pvd collection"));
    std::size_t pos = 0;
    while ((pos = text.find("<DataSet", pos)) != std::string::npos) {
      const std::size_t end = text.find('>', pos);
      if (end == std::string::npos)
        throw Error(detail::concat("'", path_, "': unterminated <DataSet> entry ", entries_.size()));
      const std::string tag = text.substr(pos, end - pos);
      std::string t, f;
      if (!attribute(tag, "timestep", t) || !attribute(tag, "file", f))
        throw Error(detail::concat("'", path_, "': <DataSet> entry ", entries_.size(),
                                   " lacks a timestep or file attribute: ", tag));
      char* stop = nullptr;
      const double time = std::strtod(t.c_str(), &stop);
      if (t.empty() || *stop != '\0' || !std::isfinite(time))
        throw Error(detail::concat("'", path_, "': <DataSet> entry ", entries_.size(),
                                   " has timestep \"", t, "\": it must be a finite number"));
      entries_.push_back({time, f});
      pos = end;
    }
  }

  std::string path_;
  std::vector<PvdEntry> entries_;
};

}  // namespace coneflow
