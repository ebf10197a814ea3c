#include "client/voice/speech_recognizer.h"

#include <fsg_model.h>
#include <jsgf.h>
#include <pocketsphinx.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>

namespace paintbrush::client::voice {
namespace {

constexpr char kGrammarSearch[] = "commands";
constexpr int kRate = 16000;

bool Readable(const std::string& path) { return std::ifstream(path).good(); }

// The audio with a noise floor (white, kNoiseFloorDb below the speech's active power, the same
// every time) under it. Near-digital silence, as synthesised or close-talking speech has between
// words, drives PocketSphinx's voice activity detection and live cepstral mean far from anything
// the acoustic model was trained on: weak onsets and nasals ("bin") are cut or misheard. With the
// floor, clean speech is decoded as speech with a little room noise is.
constexpr double kNoiseFloorDb = 20;
constexpr double kMinFloorRms = 32768.0 * 1e-3;  // -60 dBFS, for silence itself

Audio WithNoiseFloor(const Audio& audio) {
  const double rms = std::max(kMinFloorRms, std::sqrt(ActivePower(audio)) * 32768.0 *
                                                std::pow(10.0, -kNoiseFloorDb / 20.0));
  std::mt19937 random(1);
  std::normal_distribution<double> normal(0.0, rms);
  Audio out = audio;
  for (int16_t& s : out.samples) {
    s = static_cast<int16_t>(std::clamp(std::lround(s + normal(random)), -32768L, 32767L));
  }
  return out;
}

// Levenshtein distance between two phone sequences.
int EditDistance(const std::vector<std::string>& a, const std::vector<std::string>& b) {
  std::vector<int> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = static_cast<int>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    int diagonal = row[0];
    row[0] = static_cast<int>(i);
    for (size_t j = 1; j <= b.size(); ++j) {
      const int substitute = diagonal + (a[i - 1] == b[j - 1] ? 0 : 1);
      diagonal = row[j];
      row[j] = std::min({substitute, row[j] + 1, row[j - 1] + 1});
    }
  }
  return row[b.size()];
}

// The open decoder: the same acoustic model and dictionary with the general English language
// model, PocketSphinx's default beams; its dither seeded, so that a decision repeats. Null when the
// model cannot be loaded.
ps_decoder_t* OpenDecoder(const RecognizerConfig& config) {
  cmd_ln_t* args = cmd_ln_init(
      nullptr, ps_args(), TRUE, "-hmm", config.acoustic_model.c_str(), "-dict",
      config.dictionary.c_str(), "-lm", config.language_model.c_str(), "-logfn", "/dev/null",
      "-samprate", "16000", "-dither", "yes", "-seed", "1", "-remove_noise", "no", nullptr);
  ps_decoder_t* decoder = args != nullptr ? ps_init(args) : nullptr;
  if (args != nullptr) cmd_ln_free_r(args);
  return decoder;
}

}  // namespace

Result<std::unique_ptr<SpeechRecognizer>> SpeechRecognizer::Create(
    const RecognizerConfig& config, const std::vector<std::string>& classes) {
  for (const std::string& path : {config.acoustic_model + "/mdef", config.dictionary}) {
    if (!Readable(path)) {
      return Status(StatusCode::kUnavailable,
                    path + " cannot be read (is the pocketsphinx-en-us package installed?)");
    }
  }
  // Dither: digital silence (synthesised pauses) would otherwise drive the live cepstral mean
  // normalisation off. Spectral noise removal off and more Gaussians per frame: both recognise
  // synthetic and noisy speech better in the voice evaluation.
  cmd_ln_t* args =
      cmd_ln_init(nullptr, ps_args(), TRUE, "-hmm", config.acoustic_model.c_str(), "-dict",
                  config.dictionary.c_str(), "-logfn", "/dev/null", "-samprate", "16000", "-dither",
                  "yes", "-remove_noise", "no", "-topn", "16", "-maxhmmpf", "-1", nullptr);
  ps_decoder_t* decoder = args != nullptr ? ps_init(args) : nullptr;
  if (args != nullptr) cmd_ln_free_r(args);
  if (decoder == nullptr) {
    return Status(StatusCode::kUnavailable, "PocketSphinx did not load " + config.acoustic_model);
  }
  ps_decoder_t* open = nullptr;
  if (!config.language_model.empty()) {
    open = Readable(config.language_model) ? OpenDecoder(config) : nullptr;
    if (open == nullptr) {
      ps_free(decoder);
      return Status(StatusCode::kUnavailable,
                    "PocketSphinx did not load the language model " + config.language_model);
    }
  }
  std::unique_ptr<SpeechRecognizer> recognizer(new SpeechRecognizer(config, decoder, open));
  if (Status s = recognizer->UseGrammar(CommandGrammar(classes)); !s.ok()) return s;
  return recognizer;
}

SpeechRecognizer::SpeechRecognizer(const RecognizerConfig& config, ps_decoder_s* decoder,
                                   ps_decoder_s* open)
    : config_(config), decoder_(decoder), open_(open) {}

SpeechRecognizer::~SpeechRecognizer() {
  ps_free(decoder_);
  if (open_ != nullptr) ps_free(open_);
}

Status SpeechRecognizer::AddClass(const std::string& class_name) {
  CommandGrammar grammar = grammar_;
  if (!grammar.AddClass(class_name)) return Status::Ok();
  return UseGrammar(grammar);
}

Status SpeechRecognizer::UseGrammar(const CommandGrammar& grammar) {
  std::string unknown;
  for (const std::string& word : grammar.Words()) {
    char* phones = ps_lookup_word(decoder_, word.c_str());
    if (phones == nullptr) unknown += (unknown.empty() ? "" : ", ") + word;
    std::free(phones);  // allocated by PocketSphinx with malloc
  }
  if (!unknown.empty()) {
    return {StatusCode::kInvalidArgument,
            "the pronunciation dictionary has no " + unknown + " (" + config_.dictionary + ")"};
  }
  // Parsed and built here rather than by ps_set_jsgf_string, which never frees its parse tree:
  // the grammar is rebuilt with every new class.
  jsgf_t* jsgf = jsgf_parse_string(grammar.Jsgf().c_str(), nullptr);
  jsgf_rule_t* rule = jsgf != nullptr ? jsgf_get_public_rule(jsgf) : nullptr;
  fsg_model_t* fsg = rule != nullptr
                         ? jsgf_build_fsg(jsgf, rule, ps_get_logmath(decoder_),
                                          cmd_ln_float32_r(ps_get_config(decoder_), "-lw"))
                         : nullptr;
  const bool set = fsg != nullptr && ps_set_fsg(decoder_, kGrammarSearch, fsg) == 0;
  if (fsg != nullptr) fsg_model_free(fsg);  // the search keeps its own reference
  if (jsgf != nullptr) jsgf_grammar_free(jsgf);
  if (!set) {
    return {StatusCode::kInternal, "PocketSphinx refused the grammar:\n" + grammar.Jsgf()};
  }
  grammar_ = grammar;
  return Status::Ok();
}

SpeechRecognizer::Decoded SpeechRecognizer::Decode(ps_decoder_s* decoder, const char* search,
                                                   const Audio& audio_16k) {
  Decoded out;
  if (search != nullptr && ps_set_search(decoder, search) != 0) return out;
  if (ps_start_utt(decoder) != 0) return out;
  // In blocks, as live audio arrives: the live cepstral mean carries over between utterances.
  constexpr size_t kBlock = 1024;
  for (size_t at = 0; at < audio_16k.samples.size(); at += kBlock) {
    ps_process_raw(decoder, audio_16k.samples.data() + at,
                   std::min(kBlock, audio_16k.samples.size() - at), FALSE, FALSE);
  }
  ps_end_utt(decoder);
  int32 score = 0;
  const char* hypothesis = ps_get_hyp(decoder, &score);
  out.hypothesis = hypothesis != nullptr ? hypothesis : "";
  out.score = score;
  out.frames = ps_get_n_frames(decoder);
  return out;
}

std::vector<std::string> SpeechRecognizer::Phones(const std::string& words) const {
  std::vector<std::string> phones;
  std::istringstream word_stream(words);
  for (std::string word; word_stream >> word;) {
    char* pronunciation = ps_lookup_word(open_, word.c_str());
    if (pronunciation == nullptr) continue;  // a filler or a word only the model knows
    std::istringstream phone_stream(pronunciation);
    for (std::string phone; phone_stream >> phone;) phones.push_back(phone);
    std::free(pronunciation);  // allocated by PocketSphinx with malloc
  }
  return phones;
}

void SpeechRecognizer::CheckWithOpenDecoder(const Audio& audio_16k, Recognition* result) {
  result->open_words = Decode(open_, nullptr, audio_16k).hypothesis;
  const std::vector<std::string> sentence = Phones(result->words);
  if (sentence.empty()) return;
  result->open_disagreement =
      EditDistance(sentence, Phones(result->open_words)) / static_cast<double>(sentence.size());
  if (result->open_disagreement > config_.max_open_disagreement) {
    result->accepted = false;
    result->rejected_because = "the open decoder heard \"" + result->open_words + "\"";
  }
}

Recognition SpeechRecognizer::Recognize(const Audio& utterance) {
  const auto start = std::chrono::steady_clock::now();
  const Audio audio = WithNoiseFloor(Resample(utterance, kRate));
  Recognition result;
  result.audio_s = audio.DurationS();
  const Decoded grammar = Decode(decoder_, kGrammarSearch, audio);
  result.words = grammar.hypothesis;
  if (grammar.frames > 0) {
    result.confidence = grammar.score / static_cast<double>(grammar.frames);
  }
  if (result.words.empty()) {
    result.rejected_because = "no command matched (or no speech)";
  } else if (result.confidence < config_.min_confidence) {
    result.rejected_because = "confidence " + std::to_string(result.confidence) + " below " +
                              std::to_string(config_.min_confidence);
  } else if (Result<SpokenRequest> request = grammar_.Interpret(result.words); !request.ok()) {
    result.rejected_because = request.status().message();
  } else {
    result.accepted = true;
    result.request = std::move(request).value();
    if (open_ != nullptr) CheckWithOpenDecoder(audio, &result);
  }
  result.processing_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

std::vector<Recognition> SpeechRecognizer::RecognizeRecording(const Audio& recording) {
  std::vector<Recognition> results;
  for (const SampleRange& range : SplitUtterances(recording)) {
    Audio piece;
    piece.sample_rate = recording.sample_rate;
    piece.samples.assign(recording.samples.begin() + static_cast<long>(range.begin),
                         recording.samples.begin() + static_cast<long>(range.end));
    results.push_back(Recognize(piece));
  }
  return results;
}

}  // namespace paintbrush::client::voice
