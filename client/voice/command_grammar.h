// The spoken command language: the text commands of client/commands.h that make sense by voice,
// over the classes the map has (or the helper may name), as a JSGF grammar for the recogniser,
// and the recognised words back as the text command `--command` takes (which the caller parses
// with ParseTextCommand, as for typed commands; this folder does not include client/ to keep
// the folders acyclic). Two questions are answered on the glasses rather than sent: "what is
// this" (the class under the laser dot) and "where is the nearest CLASS" (an object cue).
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace paintbrush::client::voice {

// What an utterance asks for.
struct SpokenRequest {
  enum class Kind { kCommand, kWhatIsThis, kWhereIsNearest };
  Kind kind = Kind::kCommand;
  std::string words;         // as recognised ("this is a bus stop")
  std::string command_text;  // kCommand: the text command it stands for ("label bus_stop")
  std::string label_class;   // a label command: the class it names ("bus_stop")
  std::string class_name;    // kWhereIsNearest: the class asked about
  std::string confirmation;  // what the glasses say back ("bus stop", "train mode")
};

// Value type. NOT thread safe (AddClass).
class CommandGrammar {
 public:
  // Class names as the map spells them ("bus_stop", "tree"); each is spoken with '_' as a space.
  explicit CommandGrammar(const std::vector<std::string>& class_names = {});

  // Adds a class (a new one the map created); false when it was there already.
  bool AddClass(const std::string& class_name);
  const std::vector<std::string>& class_names() const { return class_names_; }

  // The grammar in JSGF, lower-case words, public rule <command>.
  std::string Jsgf() const;
  // Every distinct word the grammar can produce (for the pronunciation dictionary).
  std::vector<std::string> Words() const;
  // Every sentence of the grammar with one class per slot (the evaluation speaks each).
  std::vector<std::string> Sentences() const;

  // The request the words make; INVALID_ARGUMENT when they are not a sentence of the grammar.
  Result<SpokenRequest> Interpret(const std::string& words) const;

 private:
  std::vector<std::string> class_names_;
};

// A class name as spoken: lower case, '_' and '-' as spaces ("bus_stop" -> "bus stop").
std::string SpokenClassName(const std::string& class_name);

}  // namespace paintbrush::client::voice
