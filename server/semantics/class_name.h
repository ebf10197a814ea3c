// Text that is safe to print: class names reach legends, statistics and status messages on
// other users' screens, so a name is at most 64 bytes of UTF-8 from a repertoire of printable
// characters (ASCII; Latin-1, Latin Extended and Latin Extended Additional letters; Greek;
// Cyrillic; CJK ideographs; kana; Hangul syllables), with no control, bidirectional, zero-width or
// combining code points and no leading or trailing space. Every character of that repertoire is
// its own NFC form and none combines with its neighbours, so an accepted name is NFC: input in
// another form (a letter and a combining accent) is refused, not normalised, saying why.
#pragma once

#include <string>
#include <string_view>

#include "common/status.h"

namespace paintbrush::semantics {

inline constexpr size_t kMaxClassNameBytes = 64;

// OK, or INVALID_ARGUMENT saying what is wrong and where (the message is printable ASCII).
Status CheckClassName(std::string_view name);

// `text` quoted for a message: a name CheckClassName() accepts as it is; anything else with every
// byte outside printable ASCII as \xHH, cut after 64 bytes. For echoing names that may be unsafe.
std::string QuotedForMessage(std::string_view text);

}  // namespace paintbrush::semantics
