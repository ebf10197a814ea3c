// Offline speech commands with PocketSphinx: each utterance is decoded against a JSGF grammar of
// the command set and the current classes (client/voice/command_grammar.h), rebuilt when a class
// is created. The grammar path always names some sentence; how far its acoustic score per frame
// falls below the best-scoring state of each frame (PocketSphinx normalises path scores that
// way) says whether the sentence was said at all. Below the threshold the utterance is rejected
// and reported, never guessed. A sentence the grammar accepts is then decoded a second time with
// PocketSphinx's general English language model: the command stands only when those open words
// sound like the grammar's (their phones differ little), so speech that merely contains or
// resembles a command ("label the tree over there") is rejected too.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "client/voice/audio.h"
#include "client/voice/command_grammar.h"
#include "common/status.h"

struct ps_decoder_s;

namespace paintbrush::client::voice {

// PocketSphinx's general English language model, for RecognizerConfig::language_model.
inline constexpr char kEnglishLanguageModel[] = "/usr/share/pocketsphinx/model/en-us/en-us.lm.bin";

struct RecognizerConfig {
  // The acoustic model folder and pronunciation dictionary of the
  // pocketsphinx-en-us package.
  std::string acoustic_model = "/usr/share/pocketsphinx/model/en-us/en-us";
  std::string dictionary = "/usr/share/pocketsphinx/model/en-us/cmudict-en-us.dict";
  // Accept when the confidence (below) is at least this. On speech that is not the voice
  // evaluation's (other classes, voices, speeds, out-of-grammar sentences and noise seed) it
  // rejects almost no correctly decoded command; a stricter one also refuses commands cut from
  // a recording with short pauses.
  double min_confidence = -36;
  // The open decoder's general English trigram model; empty (the default): no second opinion.
  // On the voice_calibration speech it did not separate commands from near misses well enough
  // to be on by default.
  std::string language_model;
  // Accept when the open words' phones differ from the grammar sentence's by at most this share
  // of the sentence's phones (edit distance / sentence phones). Chosen by the eval suite
  // voice_calibration on speech that is not the voice evaluation's.
  double max_open_disagreement = 0.8;
};

// What one utterance gave.
struct Recognition {
  bool accepted = false;
  std::string words;  // the grammar's best sentence, also when rejected ("" for no speech)
  // The grammar path's score per 10 ms frame relative to each frame's best state, in
  // PocketSphinx's score units (0 = every frame fits its best state; more negative = worse).
  double confidence = 0;
  // The open decoder's words and how far their phones are from the grammar sentence's (edit
  // distance / sentence phones); negative when the open decoder did not run (the grammar had
  // rejected already).
  std::string open_words;
  double open_disagreement = -1;
  std::string rejected_because;  // when not accepted: nothing matched, low confidence, disagreed
  SpokenRequest request;         // when accepted
  double audio_s = 0, processing_s = 0;
};

// One decoder. NOT thread safe: one instance per thread.
class SpeechRecognizer {
 public:
  // UNAVAILABLE when the model files cannot be loaded; INVALID_ARGUMENT for a class word that
  // the dictionary cannot pronounce.
  static Result<std::unique_ptr<SpeechRecognizer>> Create(const RecognizerConfig& config,
                                                          const std::vector<std::string>& classes);
  ~SpeechRecognizer();
  SpeechRecognizer(const SpeechRecognizer&) = delete;
  SpeechRecognizer& operator=(const SpeechRecognizer&) = delete;

  // Makes a class recognisable from the next utterance on (the grammar is rebuilt);
  // INVALID_ARGUMENT when the dictionary cannot pronounce one of its words. A class already
  // known is OK and changes nothing.
  Status AddClass(const std::string& class_name);
  const CommandGrammar& grammar() const { return grammar_; }

  // One utterance (any sample rate; resampled to 16 kHz).
  Recognition Recognize(const Audio& utterance);
  // Every utterance of a recording, cut at pauses (SplitUtterances), in order.
  std::vector<Recognition> RecognizeRecording(const Audio& recording);

 private:
  SpeechRecognizer(const RecognizerConfig& config, ps_decoder_s* decoder, ps_decoder_s* open);
  Status UseGrammar(const CommandGrammar& grammar);
  // Decodes with the named search: the hypothesis, its score and the frame count.
  struct Decoded {
    std::string hypothesis;
    int score = 0;
    int frames = 0;
  };
  static Decoded Decode(ps_decoder_s* decoder, const char* search, const Audio& audio_16k);
  // The open decoder's second opinion on an accepted sentence: fills open_words and
  // open_disagreement, and rejects when they disagree.
  void CheckWithOpenDecoder(const Audio& audio_16k, Recognition* result);
  std::vector<std::string> Phones(const std::string& words) const;

  const RecognizerConfig config_;
  ps_decoder_s* decoder_;  // owned; the grammar search
  ps_decoder_s* open_;     // owned; the language model search, null without one
  CommandGrammar grammar_;
};

}  // namespace paintbrush::client::voice
