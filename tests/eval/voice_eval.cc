// Eval suite "voice": spoken commands (client/voice) on speech synthesised with espeak-ng. Every
// sentence of the command grammar over the street's classes is spoken by four voices at four
// speeds, with 0.3 s of pause either side, clean and with pink noise (fixed seed) at 20 dB and
// 10 dB SNR against the speech's active power; then recognised one utterance at a time.
//   cmd_accuracy_clean / _snr20 / _snr10: percent of utterances accepted as the command spoken
//     (the same text command, question or class; "a" and "an" alike).
//   cmd_rejected_percent_*: percent rejected (reported, nothing sent); the rest were wrong.
//   false_accept_percent: sentences outside the grammar accepted as a command, percent, over all
//     three noise conditions.
//   recognize_rtf: recogniser time / audio time over everything, on one thread.
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "client/sim/street_world.h"
#include "client/voice/speech_recognizer.h"
#include "client/voice/speech_synthesizer.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

using client::voice::Audio;
using client::voice::Recognition;
using client::voice::SpeechVoice;

const std::vector<SpeechVoice>& Voices() {
  static const std::vector<SpeechVoice> voices = {
      {"en-us", 175, 50}, {"en", 140, 40}, {"en-us+f3", 210, 60}, {"en-gb-x-rp+m3", 160, 50}};
  return voices;
}

// Sentences a user may say that are not commands, some with command words in them, some near
// misses of a command (a command with words around it, a question about a class).
const std::vector<std::string>& OutOfGrammar() {
  static const std::vector<std::string> sentences = {"the weather is nice today",
                                                     "please open the window",
                                                     "I would like a cup of tea",
                                                     "turn left at the corner",
                                                     "how are you doing",
                                                     "this was a good idea",
                                                     "where is my phone",
                                                     "show me the way home",
                                                     "take a picture",
                                                     "the cat sat on the mat",
                                                     "call my sister",
                                                     "good morning",
                                                     "the train is late again",
                                                     "I need a new label printer",
                                                     "what a lovely garden",
                                                     "can you hear the music",
                                                     "label the tree over there",
                                                     "is that a bus stop",
                                                     "the door is open",
                                                     "test the microphone"};
  return sentences;
}

// The street's classes as the map names them.
std::vector<std::string> StreetClassNames() {
  std::vector<std::string> names;
  for (const auto& info : client::sim::StreetClasses()) {
    if (info.name != "background") names.push_back(info.name);
  }
  names.push_back("door");
  return names;
}

struct Condition {
  const char* name;
  double snr_db;  // infinite: clean
};
constexpr Condition kConditions[] = {{"clean", INFINITY}, {"snr20", 20}, {"snr10", 10}};

struct Tally {
  int spoken = 0, correct = 0, rejected = 0;
  int out_of_grammar = 0, false_accepts = 0;
  double audio_s = 0, processing_s = 0;
};

// The sentence as one utterance: pause, speech, pause; with noise unless clean.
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

// Whether the recognition means what `expected` (a grammar sentence) means.
bool SameRequest(const Recognition& heard, const client::voice::SpokenRequest& expected) {
  return heard.accepted && heard.request.kind == expected.kind &&
         heard.request.command_text == expected.command_text &&
         heard.request.class_name == expected.class_name;
}

// Which command, voice and speed went wrong, for finding why.
void Report(const char* what, const Condition& condition, const SpeechVoice& voice,
            const std::string& sentence, const Recognition& heard) {
  Progress("voice %s: %s \"%s\" (%s, %d wpm) as \"%s\", confidence %.1f%s\n", condition.name, what,
           sentence.c_str(), voice.name.c_str(), voice.rate_wpm, heard.words.c_str(),
           heard.confidence, heard.accepted ? "" : ", rejected");
}

// One condition: every grammar sentence and every out-of-grammar one, in every voice.
Status RunCondition(const Condition& condition, client::voice::SpeechRecognizer* recognizer,
                    const client::voice::SpeechSynthesizer& synthesizer, Tally* tally) {
  std::mt19937 random(27);
  const client::voice::CommandGrammar& grammar = recognizer->grammar();
  for (const SpeechVoice& voice : Voices()) {
    for (const std::string& sentence : grammar.Sentences()) {
      Result<client::voice::SpokenRequest> expected = grammar.Interpret(sentence);
      if (!expected.ok()) return expected.status();
      Result<Audio> audio = Utterance(synthesizer, sentence, voice, condition, &random);
      if (!audio.ok()) return audio.status();
      const Recognition heard = recognizer->Recognize(*audio);
      ++tally->spoken;
      tally->correct += SameRequest(heard, *expected);
      if (!SameRequest(heard, *expected)) Report("missed", condition, voice, sentence, heard);
      tally->rejected += !heard.accepted;
      tally->audio_s += heard.audio_s;
      tally->processing_s += heard.processing_s;
    }
    for (const std::string& sentence : OutOfGrammar()) {
      Result<Audio> audio = Utterance(synthesizer, sentence, voice, condition, &random);
      if (!audio.ok()) return audio.status();
      const Recognition heard = recognizer->Recognize(*audio);
      ++tally->out_of_grammar;
      tally->false_accepts += heard.accepted;
      if (heard.accepted) Report("falsely accepted", condition, voice, sentence, heard);
      tally->audio_s += heard.audio_s;
      tally->processing_s += heard.processing_s;
    }
  }
  return Status::Ok();
}

double Percent(int part, int whole) { return whole > 0 ? 100.0 * part / whole : 0.0; }

Result<Metrics> RunVoiceEval(const SuiteOptions& /*options*/) {
  auto recognizer = client::voice::SpeechRecognizer::Create({}, StreetClassNames());
  if (!recognizer.ok()) return recognizer.status();
  auto synthesizer = client::voice::SpeechSynthesizer::Create();
  if (!synthesizer.ok()) return synthesizer.status();
  Metrics accuracy, rejected;
  Tally all;
  for (const Condition& condition : kConditions) {
    Tally tally;
    if (Status s = RunCondition(condition, recognizer->get(), **synthesizer, &tally); !s.ok()) {
      return s;
    }
    Progress("voice %s: %d/%d correct, %d rejected, %d/%d out-of-grammar accepted\n",
             condition.name, tally.correct, tally.spoken, tally.rejected, tally.false_accepts,
             tally.out_of_grammar);
    accuracy.emplace_back(std::string("cmd_accuracy_") + condition.name,
                          Percent(tally.correct, tally.spoken));
    rejected.emplace_back(std::string("cmd_rejected_percent_") + condition.name,
                          Percent(tally.rejected, tally.spoken));
    all.out_of_grammar += tally.out_of_grammar;
    all.false_accepts += tally.false_accepts;
    all.audio_s += tally.audio_s;
    all.processing_s += tally.processing_s;
  }
  Metrics metrics = accuracy;
  metrics.insert(metrics.end(), rejected.begin(), rejected.end());
  metrics.emplace_back("false_accept_percent", Percent(all.false_accepts, all.out_of_grammar));
  metrics.emplace_back("recognize_rtf", all.processing_s / all.audio_s);
  return metrics;
}

}  // namespace

Suite VoiceEvalSuite() {
  return {"voice",
          "Spoken commands: espeak-ng speech of the grammar, clean and at 20/10 dB SNR",
          {},
          RunVoiceEval};
}

}  // namespace paintbrush::bench
