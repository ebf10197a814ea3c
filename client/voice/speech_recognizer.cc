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
  std::unique_ptr<SpeechRecognizer> recognizer(new SpeechRecognizer(config, decoder));
  if (Status s = recognizer->UseGrammar(CommandGrammar(classes)); !s.ok()) return s;
  return recognizer;
}

SpeechRecognizer::SpeechRecognizer(const RecognizerConfig& config, ps_decoder_s* decoder)
    : config_(config), decoder_(decoder) {}

SpeechRecognizer::~SpeechRecognizer() { ps_free(decoder_); }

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

SpeechRecognizer::Decoded SpeechRecognizer::Decode(const char* search, const Audio& audio_16k) {
  Decoded out;
  if (ps_set_search(decoder_, search) != 0 || ps_start_utt(decoder_) != 0) return out;
  // In blocks, as live audio arrives: the live cepstral mean carries over between utterances.
  constexpr size_t kBlock = 1024;
  for (size_t at = 0; at < audio_16k.samples.size(); at += kBlock) {
    ps_process_raw(decoder_, audio_16k.samples.data() + at,
                   std::min(kBlock, audio_16k.samples.size() - at), FALSE, FALSE);
  }
  ps_end_utt(decoder_);
  int32 score = 0;
  const char* hypothesis = ps_get_hyp(decoder_, &score);
  out.hypothesis = hypothesis != nullptr ? hypothesis : "";
  out.score = score;
  out.frames = ps_get_n_frames(decoder_);
  return out;
}

Recognition SpeechRecognizer::Recognize(const Audio& utterance) {
  const auto start = std::chrono::steady_clock::now();
  const Audio audio = WithNoiseFloor(Resample(utterance, kRate));
  Recognition result;
  result.audio_s = audio.DurationS();
  const Decoded grammar = Decode(kGrammarSearch, audio);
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
