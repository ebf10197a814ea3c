#include "server/semantics/class_name.h"

#include <cstdint>
#include <cstdio>
#include <optional>

namespace paintbrush::semantics {
namespace {

struct Range {
  char32_t first, last;
};

// The repertoire: ranges of printable characters that are NFC and combine with nothing
// (NFC_Quick_Check = Yes, canonical combining class 0, no composition with a following mark).
constexpr Range kAllowed[] = {
    {0x0020, 0x007E},                    // ASCII
    {0x00A1, 0x00AC}, {0x00AE, 0x00FF},  // Latin-1 (no NBSP, no soft hyphen)
    {0x0100, 0x024F},                    // Latin Extended-A and -B
    {0x0370, 0x0373}, {0x0375, 0x0377}, {0x037A, 0x037D}, {0x037F, 0x037F},  // Greek
    {0x0384, 0x0386}, {0x0388, 0x038A}, {0x038C, 0x038C}, {0x038E, 0x03A1},
    {0x03A3, 0x03FF}, {0x0400, 0x0482}, {0x048A, 0x052F},  // Cyrillic (no combining marks)
    {0x1E00, 0x1EFF},                                      // Latin Extended Additional
    {0x3041, 0x3096}, {0x309B, 0x309F},                    // Hiragana (no combining voicing marks)
    {0x30A0, 0x30FF},                                      // Katakana
    {0x4E00, 0x9FFF},                                      // CJK Unified Ideographs
    {0xAC00, 0xD7A3},                                      // Hangul syllables
};

bool InRanges(char32_t c, const Range* begin, const Range* end) {
  for (const Range* r = begin; r != end; ++r) {
    if (c >= r->first && c <= r->last) return true;
  }
  return false;
}

// Why a code point outside the repertoire is refused, for the message.
std::string Why(char32_t c) {
  static constexpr Range kBidi[] = {
      {0x061C, 0x061C}, {0x200E, 0x200F}, {0x202A, 0x202E}, {0x2066, 0x2069}};
  static constexpr Range kZeroWidth[] = {
      {0x180E, 0x180E}, {0x200B, 0x200D}, {0x2060, 0x2064}, {0xFEFF, 0xFEFF}};
  static constexpr Range kCombining[] = {{0x0300, 0x036F}, {0x0483, 0x0489}, {0x1AB0, 0x1AFF},
                                         {0x1DC0, 0x1DFF}, {0x20D0, 0x20FF}, {0x3099, 0x309A},
                                         {0xFE20, 0xFE2F}};
  if (c < 0x20 || (c >= 0x7F && c <= 0x9F)) return "a control character";
  if (InRanges(c, std::begin(kBidi), std::end(kBidi))) return "a bidirectional control";
  if (InRanges(c, std::begin(kZeroWidth), std::end(kZeroWidth))) return "a zero-width character";
  if (InRanges(c, std::begin(kCombining), std::end(kCombining))) {
    return "a combining mark (names must be NFC: write the precomposed letter)";
  }
  return "not a character class names may use (letters, digits, punctuation of Latin, Greek, "
         "Cyrillic, CJK, kana and Hangul, in NFC)";
}

std::string CodePoint(char32_t c) {
  char text[16];
  std::snprintf(text, sizeof(text), "U+%04X", static_cast<unsigned>(c));
  return text;
}

// The code point starting at text[*i] (advancing *i past it); nullopt for invalid UTF-8
// (bad lead or continuation bytes, overlong forms, surrogates, beyond U+10FFFF).
std::optional<char32_t> NextCodePoint(std::string_view text, size_t* i) {
  const auto byte = [&](size_t k) { return static_cast<uint8_t>(text[k]); };
  const uint8_t lead = byte(*i);
  int extra = 0;
  char32_t c = 0, least = 0;
  if (lead < 0x80) {
    ++*i;
    return lead;
  } else if ((lead & 0xE0) == 0xC0) {
    extra = 1, c = lead & 0x1F, least = 0x80;
  } else if ((lead & 0xF0) == 0xE0) {
    extra = 2, c = lead & 0x0F, least = 0x800;
  } else if ((lead & 0xF8) == 0xF0) {
    extra = 3, c = lead & 0x07, least = 0x10000;
  } else {
    return std::nullopt;
  }
  if (*i + extra >= text.size()) return std::nullopt;
  for (int k = 1; k <= extra; ++k) {
    const uint8_t b = byte(*i + k);
    if ((b & 0xC0) != 0x80) return std::nullopt;
    c = (c << 6) | (b & 0x3F);
  }
  if (c < least || c > 0x10FFFF || (c >= 0xD800 && c <= 0xDFFF)) return std::nullopt;
  *i += 1 + extra;
  return c;
}

Status Refuse(std::string why) {
  return {StatusCode::kInvalidArgument, "class name " + std::move(why)};
}

}  // namespace

Status CheckClassName(std::string_view name) {
  if (name.empty()) return Refuse("is empty: a class needs a name");
  if (name.size() > kMaxClassNameBytes) {
    return Refuse("of " + std::to_string(name.size()) + " bytes is longer than " +
                  std::to_string(kMaxClassNameBytes) + " bytes");
  }
  if (name.front() == ' ' || name.back() == ' ') {
    return Refuse("starts or ends with a space");
  }
  int index = 0;
  for (size_t i = 0; i < name.size(); ++index) {
    const size_t at = i;
    const std::optional<char32_t> c = NextCodePoint(name, &i);
    if (!c) return Refuse("is not valid UTF-8 at byte " + std::to_string(at));
    if (!InRanges(*c, std::begin(kAllowed), std::end(kAllowed))) {
      return Refuse("has " + CodePoint(*c) + " at character " + std::to_string(index) + ": " +
                    Why(*c));
    }
  }
  return Status::Ok();
}

std::string QuotedForMessage(std::string_view text) {
  if (CheckClassName(text).ok()) return "'" + std::string(text) + "'";
  std::string out = "'";
  for (size_t i = 0; i < text.size() && i < kMaxClassNameBytes; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7F && c != '\\' && c != '\'') {
      out += static_cast<char>(c);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof(hex), "\\x%02X", c);
      out += hex;
    }
  }
  if (text.size() > kMaxClassNameBytes) out += "...";
  return out + "'";
}

}  // namespace paintbrush::semantics
