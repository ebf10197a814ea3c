// Eval suite "voice_calibration": chooses the recogniser's open-decoder threshold
// (RecognizerConfig::max_open_disagreement) on speech that is not the voice evaluation's: other
// classes, voices, speeds, out-of-grammar sentences (mostly near misses) and noise seed; clean
// and at 20 dB SNR. Every utterance is recognised once with the open check reporting but not
// rejecting, then each candidate threshold is applied to the recorded disagreements.
//   cmd_accuracy_clean / _snr20: percent of grammar sentences accepted as the command spoken, at
//     the configured threshold.
//   false_accept_percent: out-of-grammar sentences accepted, percent, both conditions, at the
//     configured threshold.
//   grammar_only_*: the same without the open decoder (what the grammar's confidence alone gives).
//   chosen_max_open_disagreement: the largest candidate threshold whose false accepts are at most
//     1 % (half the target, for margin); the configured default should not exceed it.
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "client/voice/speech_recognizer.h"
#include "client/voice/speech_synthesizer.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

using client::voice::Audio;
using client::voice::Recognition;
using client::voice::SpeechVoice;

const std::vector<std::string>& CalibrationClasses() {
  static const std::vector<std::string> classes = {"bench", "window",  "fence",         "sign",
                                                   "wall",  "bicycle", "traffic_light", "hedge"};
  return classes;
}

const std::vector<SpeechVoice>& CalibrationVoices() {
  static const std::vector<SpeechVoice> voices = {
      {"en-us+m2", 165, 50}, {"en-gb-x-rp+f4", 190, 50}, {"en-us+m7", 150, 50}};
  return voices;
}

// Not commands; most are near misses (command words with others around them).
const std::vector<std::string>& CalibrationOutOfGrammar() {
  static const std::vector<std::string> sentences = {
      "label the bench please",     "is this a wall",
      "this is not a fence",        "train the model now",
      "test it again tomorrow",     "highlight the whole page",
      "turn the highlight off",     "what is that noise",
      "where is the nearest shop",  "show me the labels",
      "annotate the report",        "the hedge needs cutting",
      "my bicycle has a flat tyre", "wait for the traffic light",
      "close the window",           "sit on the bench",
      "always look both ways",      "read the sign out loud",
      "paint the wall white",       "I lost my keys"};
  return sentences;
}

struct Condition {
  const char* name;
  double snr_db;  // infinite: clean
};
constexpr Condition kConditions[] = {{"clean", INFINITY}, {"snr20", 20}};

// One recognised utterance, as far as the threshold's choice needs it.
struct Outcome {
  int condition = 0;
  bool in_grammar = false;
  bool grammar_right = false;  // in grammar: accepted by the grammar as the command spoken
  bool grammar_accepted = false;
  double disagreement = -1;  // the open decoder's, when the grammar accepted
};

Result<Audio> Utterance(const client::voice::SpeechSynthesizer& synthesizer,
                        const std::string& sentence, const SpeechVoice& voice,
                        const Condition& condition, std::mt19937* random) {
  Result<Audio> speech = synthesizer.Synthesize(sentence, voice);
  if (!speech.ok()) return speech.status();
  Audio audio = client::voice::Silence(0.3, speech->sample_rate);
  client::voice::Append(*speech, &audio);
  client::voice::Append(client::voice::Silence(0.3, speech->sample_rate), &audio);
  if (std::isfinite(condition.snr_db)) {
    audio = client::voice::AddNoise(audio, condition.snr_db, /*pink=*/true, random);
  }
  return audio;
}

Outcome OutcomeOf(const Recognition& heard, int condition,
                  const client::voice::SpokenRequest* expected) {
  Outcome out;
  out.condition = condition;
  out.in_grammar = expected != nullptr;
  // The recogniser runs the open decoder exactly when the grammar accepted.
  out.grammar_accepted = heard.open_disagreement >= 0 || heard.accepted;
  out.grammar_right = expected != nullptr && out.grammar_accepted &&
                      heard.request.kind == expected->kind &&
                      heard.request.command_text == expected->command_text &&
                      heard.request.class_name == expected->class_name;
  out.disagreement = heard.open_disagreement;
  return out;
}

// Every grammar sentence and out-of-grammar sentence in every voice, in both conditions.
Result<std::vector<Outcome>> RecogniseAll(client::voice::SpeechRecognizer* recognizer,
                                          const client::voice::SpeechSynthesizer& synthesizer) {
  std::vector<Outcome> outcomes;
  const client::voice::CommandGrammar& grammar = recognizer->grammar();
  for (int c = 0; c < static_cast<int>(std::size(kConditions)); ++c) {
    std::mt19937 random(3);
    for (const SpeechVoice& voice : CalibrationVoices()) {
      for (const std::string& sentence : grammar.Sentences()) {
        Result<client::voice::SpokenRequest> expected = grammar.Interpret(sentence);
        if (!expected.ok()) return expected.status();
        Result<Audio> audio = Utterance(synthesizer, sentence, voice, kConditions[c], &random);
        if (!audio.ok()) return audio.status();
        outcomes.push_back(OutcomeOf(recognizer->Recognize(*audio), c, &*expected));
      }
      for (const std::string& sentence : CalibrationOutOfGrammar()) {
        Result<Audio> audio = Utterance(synthesizer, sentence, voice, kConditions[c], &random);
        if (!audio.ok()) return audio.status();
        const Recognition heard = recognizer->Recognize(*audio);
        if (heard.open_disagreement >= 0) {
          Progress("voice_calibration %s: \"%s\" (%s) grammar \"%s\", open \"%s\", %.2f\n",
                   kConditions[c].name, sentence.c_str(), voice.name.c_str(), heard.words.c_str(),
                   heard.open_words.c_str(), heard.open_disagreement);
        }
        outcomes.push_back(OutcomeOf(heard, c, nullptr));
      }
    }
  }
  return outcomes;
}

// Accuracy per condition and false accepts with the open check at `threshold`.
struct Figures {
  double accuracy[std::size(kConditions)] = {};
  double false_accept_percent = 0;
};

Figures FiguresAt(const std::vector<Outcome>& outcomes, double threshold) {
  int spoken[std::size(kConditions)] = {}, right[std::size(kConditions)] = {};
  int out_of_grammar = 0, false_accepts = 0;
  for (const Outcome& o : outcomes) {
    const bool passes = o.grammar_accepted && o.disagreement <= threshold;
    if (o.in_grammar) {
      ++spoken[o.condition];
      right[o.condition] += o.grammar_right && passes;
    } else {
      ++out_of_grammar;
      false_accepts += passes;
    }
  }
  Figures figures;
  for (size_t c = 0; c < std::size(kConditions); ++c) {
    figures.accuracy[c] = spoken[c] > 0 ? 100.0 * right[c] / spoken[c] : 0.0;
  }
  figures.false_accept_percent = out_of_grammar > 0 ? 100.0 * false_accepts / out_of_grammar : 0;
  return figures;
}

// The sweep over candidate thresholds: the largest with false accepts at most 1 %.
double ChooseThreshold(const std::vector<Outcome>& outcomes) {
  double chosen = 0;
  for (int step = 1; step <= 20; ++step) {
    const double threshold = 0.05 * step;
    const Figures f = FiguresAt(outcomes, threshold);
    Progress("voice_calibration: threshold %.2f: clean %.1f %%, snr20 %.1f %%, false %.1f %%\n",
             threshold, f.accuracy[0], f.accuracy[1], f.false_accept_percent);
    if (f.false_accept_percent <= 1.0) chosen = threshold;
  }
  return chosen;
}

Result<Metrics> RunVoiceCalibration(const SuiteOptions& /*options*/) {
  client::voice::RecognizerConfig config;
  config.language_model = client::voice::kEnglishLanguageModel;
  const double configured = config.max_open_disagreement;
  config.max_open_disagreement = std::numeric_limits<double>::infinity();  // report, not reject
  auto recognizer = client::voice::SpeechRecognizer::Create(config, CalibrationClasses());
  if (!recognizer.ok()) return recognizer.status();
  auto synthesizer = client::voice::SpeechSynthesizer::Create();
  if (!synthesizer.ok()) return synthesizer.status();
  Result<std::vector<Outcome>> outcomes = RecogniseAll(recognizer->get(), **synthesizer);
  if (!outcomes.ok()) return outcomes.status();
  const Figures at_configured = FiguresAt(*outcomes, configured);
  const Figures grammar_only = FiguresAt(*outcomes, std::numeric_limits<double>::infinity());
  Metrics metrics;
  for (size_t c = 0; c < std::size(kConditions); ++c) {
    metrics.emplace_back(std::string("cmd_accuracy_") + kConditions[c].name,
                         at_configured.accuracy[c]);
  }
  metrics.emplace_back("false_accept_percent", at_configured.false_accept_percent);
  for (size_t c = 0; c < std::size(kConditions); ++c) {
    metrics.emplace_back(std::string("grammar_only_accuracy_") + kConditions[c].name,
                         grammar_only.accuracy[c]);
  }
  metrics.emplace_back("grammar_only_false_accept_percent", grammar_only.false_accept_percent);
  metrics.emplace_back("configured_max_open_disagreement", configured);
  metrics.emplace_back("chosen_max_open_disagreement", ChooseThreshold(*outcomes));
  return metrics;
}

}  // namespace

Suite VoiceCalibrationEvalSuite() {
  return {"voice_calibration",
          "Chooses the open decoder's threshold on speech that is not the voice suite's",
          {},
          RunVoiceCalibration};
}

}  // namespace paintbrush::bench
