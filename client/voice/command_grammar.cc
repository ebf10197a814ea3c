#include "client/voice/command_grammar.h"

#include <algorithm>
#include <cctype>
#include <set>
#include <sstream>

namespace paintbrush::client::voice {
namespace {

constexpr char kClassSlot[] = "<class>";

// One spoken form. `spoken` is a JSGF expansion in which <class> stands for any class;
// `text` is the text command it means, "{}" replaced by the class; empty for the questions.
struct Phrase {
  const char* spoken;
  const char* text;
  SpokenRequest::Kind kind;
  const char* confirmation;  // "{}" the class(es) as spoken, "{words}" what was said
  // The sentences the evaluation speaks for it ("{}" the class, "{a}" its article).
  std::vector<const char*> examples;
};

// The command set by voice: one row per spoken form of client/commands.h's commands.
const std::vector<Phrase>& Phrases() {
  using K = SpokenRequest::Kind;
  static const std::vector<Phrase> phrases = {
      {"label <class>", "label {}", K::kCommand, "{}", {"label {}"}},
      {"this is [a | an] <class>", "label {}", K::kCommand, "{}", {"this is {a} {}"}},
      {"train", "train", K::kCommand, "train mode", {"train"}},
      {"test", "test", K::kCommand, "test mode", {"test"}},
      {"annotate", "annotate", K::kCommand, "annotate mode", {"annotate"}},
      {"always on", "always on", K::kCommand, "always on mode", {"always on"}},
      {"highlight <class> [and <class>]",
       "highlight {}",
       K::kCommand,
       "highlighting {}",
       {"highlight {}"}},
      {"highlight off", "show labels", K::kCommand, "highlight off", {"highlight off"}},
      {"show labels", "show labels", K::kCommand, "showing labels", {"show labels"}},
      {"show colour", "show colour", K::kCommand, "showing colour", {"show colour"}},
      {"what is this", "", K::kWhatIsThis, "{words}", {"what is this"}},
      {"where is the nearest <class>",
       "",
       K::kWhereIsNearest,
       "{words}",
       {"where is the nearest {}"}},
  };
  return phrases;
}

std::vector<std::string> SplitWords(const std::string& text) {
  std::vector<std::string> words;
  std::istringstream in(text);
  for (std::string w; in >> w;) {
    for (char& c : w) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    words.push_back(w);
  }
  return words;
}

std::string JoinWords(const std::vector<std::string>& words, size_t from, size_t to) {
  std::string out;
  for (size_t i = from; i < to; ++i) out += (out.empty() ? "" : " ") + words[i];
  return out;
}

std::string Replace(std::string text, const std::string& key, const std::string& value) {
  for (size_t at = text.find(key); at != std::string::npos;
       at = text.find(key, at + value.size())) {
    text.replace(at, key.size(), value);
  }
  return text;
}

// Matches `words[at...]` against the expansion's tokens from `token`, filling `classes` with the
// class names the <class> slots took. A small backtracking matcher for the subset of JSGF the
// phrase table uses: words, <class>, [optional groups] with '|' alternatives of single words.
bool Match(const std::vector<std::string>& tokens, size_t token,
           const std::vector<std::string>& words, size_t at,
           const std::vector<std::string>& classes, std::vector<std::string>* taken);

bool MatchOptional(const std::vector<std::string>& tokens, size_t token,
                   const std::vector<std::string>& words, size_t at,
                   const std::vector<std::string>& classes, std::vector<std::string>* taken) {
  size_t close = token;
  while (close < tokens.size() && tokens[close] != "]") ++close;
  // Skipped.
  if (Match(tokens, close + 1, words, at, classes, taken)) return true;
  // Taken: a run of alternatives separated by '|'; each alternative a sequence of tokens.
  std::vector<std::string> alternative;
  for (size_t t = token + 1; t <= close; ++t) {
    if (t == close || tokens[t] == "|") {
      std::vector<std::string> rest = alternative;
      rest.insert(rest.end(), tokens.begin() + static_cast<long>(close) + 1, tokens.end());
      const size_t before = taken->size();
      if (Match(rest, 0, words, at, classes, taken)) return true;
      taken->resize(before);
      alternative.clear();
    } else {
      alternative.push_back(tokens[t]);
    }
  }
  return false;
}

bool Match(const std::vector<std::string>& tokens, size_t token,
           const std::vector<std::string>& words, size_t at,
           const std::vector<std::string>& classes, std::vector<std::string>* taken) {
  if (token == tokens.size()) return at == words.size();
  if (tokens[token] == "[") return MatchOptional(tokens, token, words, at, classes, taken);
  if (tokens[token] == kClassSlot) {
    for (const std::string& name : classes) {
      const std::vector<std::string> spoken = SplitWords(SpokenClassName(name));
      if (at + spoken.size() > words.size() ||
          !std::equal(spoken.begin(), spoken.end(), words.begin() + static_cast<long>(at))) {
        continue;
      }
      taken->push_back(name);
      if (Match(tokens, token + 1, words, at + spoken.size(), classes, taken)) return true;
      taken->pop_back();
    }
    return false;
  }
  return at < words.size() && words[at] == tokens[token] &&
         Match(tokens, token + 1, words, at + 1, classes, taken);
}

// An expansion's tokens: words, "<class>", "[", "]", "|".
std::vector<std::string> Tokens(const std::string& spoken) {
  std::string spaced;
  for (char c : spoken) {
    if (c == '[' || c == ']' || c == '|') {
      spaced += std::string(" ") + c + " ";
    } else {
      spaced += c;
    }
  }
  std::vector<std::string> tokens;
  std::istringstream in(spaced);
  for (std::string t; in >> t;) tokens.push_back(t);
  return tokens;
}

std::string Article(const std::string& spoken_class) {
  return std::string("aeiou").find(spoken_class[0]) != std::string::npos ? "an" : "a";
}

}  // namespace

std::string SpokenClassName(const std::string& class_name) {
  std::string out;
  for (char c : class_name) {
    const char lower = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    out += lower == '_' || lower == '-' ? ' ' : lower;
  }
  return JoinWords(SplitWords(out), 0, SplitWords(out).size());
}

CommandGrammar::CommandGrammar(const std::vector<std::string>& class_names) {
  for (const std::string& name : class_names) AddClass(name);
}

bool CommandGrammar::AddClass(const std::string& class_name) {
  const std::string spoken = SpokenClassName(class_name);
  if (spoken.empty()) return false;
  for (const std::string& name : class_names_) {
    if (SpokenClassName(name) == spoken) return false;
  }
  class_names_.push_back(class_name);
  return true;
}

std::string CommandGrammar::Jsgf() const {
  std::string out = "#JSGF V1.0;\ngrammar paintbrush;\n";
  if (!class_names_.empty()) {
    out += "<class> = ";
    for (size_t i = 0; i < class_names_.size(); ++i) {
      out += (i > 0 ? " | " : "") + SpokenClassName(class_names_[i]);
    }
    out += ";\n";
  }
  out += "public <command> = ";
  bool first = true;
  for (const Phrase& phrase : Phrases()) {
    const std::string spoken = phrase.spoken;
    if (class_names_.empty() && spoken.find(kClassSlot) != std::string::npos) continue;
    out += (first ? "" : "\n    | ") + std::string("(") + spoken + ")";
    first = false;
  }
  return out + ";\n";
}

std::vector<std::string> CommandGrammar::Words() const {
  std::set<std::string> words;
  for (const Phrase& phrase : Phrases()) {
    for (const std::string& t : Tokens(phrase.spoken)) {
      if (t != kClassSlot && t != "[" && t != "]" && t != "|") words.insert(t);
    }
  }
  for (const std::string& name : class_names_) {
    for (const std::string& w : SplitWords(SpokenClassName(name))) words.insert(w);
  }
  return {words.begin(), words.end()};
}

std::vector<std::string> CommandGrammar::Sentences() const {
  std::vector<std::string> sentences;
  for (const Phrase& phrase : Phrases()) {
    for (const std::string example : phrase.examples) {
      if (example.find("{}") == std::string::npos) {
        sentences.push_back(example);
        continue;
      }
      for (const std::string& name : class_names_) {
        const std::string spoken = SpokenClassName(name);
        sentences.push_back(Replace(Replace(example, "{a}", Article(spoken)), "{}", spoken));
      }
    }
  }
  return sentences;
}

Result<SpokenRequest> CommandGrammar::Interpret(const std::string& words) const {
  const std::vector<std::string> said = SplitWords(words);
  for (const Phrase& phrase : Phrases()) {
    std::vector<std::string> taken;
    if (!Match(Tokens(phrase.spoken), 0, said, 0, class_names_, &taken)) continue;
    SpokenRequest request;
    request.kind = phrase.kind;
    request.words = JoinWords(said, 0, said.size());
    std::string classes, spoken;
    for (const std::string& name : taken) {
      classes += (classes.empty() ? "" : " and ") + name;
      spoken += (spoken.empty() ? "" : " and ") + SpokenClassName(name);
    }
    request.confirmation =
        Replace(Replace(phrase.confirmation, "{words}", request.words), "{}", spoken);
    if (phrase.kind == SpokenRequest::Kind::kWhereIsNearest) request.class_name = taken.at(0);
    if (phrase.kind != SpokenRequest::Kind::kCommand) return request;
    request.command_text = Replace(phrase.text, "{}", classes);
    if (request.command_text.rfind("label ", 0) == 0) request.label_class = taken.at(0);
    return request;
  }
  return Status(StatusCode::kInvalidArgument,
                "\"" + words + "\" is not a spoken command (" + std::to_string(Phrases().size()) +
                    " forms over " + std::to_string(class_names_.size()) + " classes)");
}

}  // namespace paintbrush::client::voice
