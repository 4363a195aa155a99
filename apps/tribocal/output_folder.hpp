// The one way the commands put their results in place: every file is written
// into a hidden staging folder inside the output folder and moved into place
// only when the command succeeds, so that a failed run leaves no partial
// result file behind; a run removes the results of an earlier run that it
// does not write itself, and an output folder it made it removes again when
// it fails.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tribo/dem/errors.hpp"

namespace tribo::app {

class OutputFolder {
 public:
  struct Layout {
    // The staging folder, relative to the output folder. It is made anew
    // (an earlier run's leftovers removed) and removed when this ends.
    std::string staging = ".partial-fit";
    // A file (relative to the output folder) that lists the stale names
    // while a commit is under way, so that a commit a kill interrupted is
    // finished by the next run (FinishCommit); "" for none.
    std::string marker;
    bool create_target = true;                  // make the output folder when it is missing
    bool remove_made_target_on_failure = true;  // when nothing but other files came into it
    // The destructor removes the staging folder; false when it lies in a
    // folder whose owner removes it (or keeps it, for a run to resume).
    bool remove_staging = true;
  };

  // A move into the output folder that failed; `reason` is the system's word.
  class CommitFailure : public InputError {
   public:
    CommitFailure(const std::string& what, std::string reason) : InputError(what), reason_(std::move(reason)) {}
    const std::string& reason() const { return reason_; }

   private:
    std::string reason_;
  };

  // `outputs`: every name the command may write (see Commit). Throws
  // tribo::InputError ("output folder 'X' is not writable ...") when the
  // staging folder cannot be made or written.
  OutputFolder(const std::filesystem::path& target, std::vector<std::string> outputs, Layout layout);
  OutputFolder(const std::filesystem::path& target, std::vector<std::string> outputs)
      : OutputFolder(target, std::move(outputs), Layout{}) {}
  OutputFolder(const OutputFolder&) = delete;  // its destructor may remove the staging folder: one owner
  OutputFolder& operator=(const OutputFolder&) = delete;
  ~OutputFolder();

  const std::filesystem::path& target() const { return target_; }
  // Where a result file is written before Commit.
  std::filesystem::path File(const std::string& name) const { return path_ / name; }
  // Removes the `outputs` this run did not write from the output folder (an
  // earlier run's, which would not match the new ones), then moves every
  // staged file into it; `after_move` runs before the marker goes. Throws
  // CommitFailure.
  void Commit(const std::function<void()>& after_move = {});
  // Finishes the commit a kill interrupted in `target` (when its marker is
  // there); false when there was none.
  static bool FinishInterruptedCommit(const std::filesystem::path& target, const Layout& layout,
                                      const std::function<void()>& after_move = {});

 private:
  static void MoveIn(const std::filesystem::path& target, const Layout& layout, const std::function<void()>& after_move);

  std::filesystem::path target_, path_;
  std::vector<std::string> outputs_;
  Layout layout_;
  bool made_target_ = false, committed_ = false;
};

// One file written whole or not at all, through an OutputFolder: staged in a
// hidden folder beside it, then moved over it. Its folder must exist.
// Throws tribo::InputError (OutputFolder::CommitFailure for the move).
void WriteFileWhole(const std::filesystem::path& path, const std::string& text);

// Writes `text` to `path`; tribo::InputError ("cannot write PATH") when it cannot.
void WriteText(const std::filesystem::path& path, const std::string& text);

}  // namespace tribo::app
