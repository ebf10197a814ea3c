// Offline speech commands with PocketSphinx: each utterance is decoded against a JSGF grammar of
// the command set and the current classes (client/voice/command_grammar.h), rebuilt when a class
// is created. The grammar path always names some sentence; how far its acoustic score per frame
// falls below the best-scoring state of each frame (PocketSphinx normalises path scores that
// way) says whether the sentence was said at all. Below the threshold the utterance is rejected
// and reported, never guessed.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "client/voice/audio.h"
#include "client/voice/command_grammar.h"
#include "common/status.h"

struct ps_decoder_s;

namespace paintbrush::client::voice {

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
};

// What one utterance gave.
struct Recognition {
  bool accepted = false;
  std::string words;  // the grammar's best sentence, also when rejected ("" for no speech)
  // The grammar path's score per 10 ms frame relative to each frame's best state, in
  // PocketSphinx's score units (0 = every frame fits its best state; more negative = worse).
  double confidence = 0;
  std::string rejected_because;  // when not accepted: nothing matched, low confidence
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
  SpeechRecognizer(const RecognizerConfig& config, ps_decoder_s* decoder);
  Status UseGrammar(const CommandGrammar& grammar);
  // Decodes with the named search: the hypothesis, its score and the frame count.
  struct Decoded {
    std::string hypothesis;
    int score = 0;
    int frames = 0;
  };
  Decoded Decode(const char* search, const Audio& audio_16k);

  const RecognizerConfig config_;
  ps_decoder_s* decoder_;  // owned
  CommandGrammar grammar_;
};

}  // namespace paintbrush::client::voice
