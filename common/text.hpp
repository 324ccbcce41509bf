#pragma once
// Checks on text read from files, so that a damaged or foreign string is refused where it is
// read (naming the file), not later by a JSON writer that cannot encode it.
#include <cstddef>
#include <string>
#include <string_view>

namespace granflow {

// The offset of the first byte of `s` that is not well-formed UTF-8 (RFC 3629: no overlong
// forms, no surrogates, at most U+10FFFF), or npos when all of it is.
inline std::size_t first_invalid_utf8(std::string_view s) {
  std::size_t k = 0;
  while (k < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[k]);
    std::size_t n = 0;
    unsigned char lo = 0x80, hi = 0xBF;  // range of the second byte
    if (c < 0x80) n = 0;
    else if (c >= 0xC2 && c <= 0xDF) n = 1;
    else if (c == 0xE0) n = 2, lo = 0xA0;
    else if ((c >= 0xE1 && c <= 0xEC) || c == 0xEE || c == 0xEF) n = 2;
    else if (c == 0xED) n = 2, hi = 0x9F;
    else if (c == 0xF0) n = 3, lo = 0x90;
    else if (c >= 0xF1 && c <= 0xF3) n = 3;
    else if (c == 0xF4) n = 3, hi = 0x8F;
    else return k;
    if (s.size() - k - 1 < n) return k;
    for (std::size_t m = 1; m <= n; ++m) {
      const unsigned char d = static_cast<unsigned char>(s[k + m]);
      if (m == 1 ? (d < lo || d > hi) : (d < 0x80 || d > 0xBF)) return k;
    }
    k += n + 1;
  }
  return std::string_view::npos;
}

inline bool is_valid_utf8(std::string_view s) { return first_invalid_utf8(s) == std::string_view::npos; }

// `s` as one word of a POSIX shell command: in single quotes (each ' as '\''), for scripts.
inline std::string shell_quote(std::string_view s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

// The characters a shell leaves as they are (and an #SBATCH line carries) without quotes.
inline constexpr std::string_view kPlainWordCharacters =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_./-+=:,@%";

// A path as one word of a command a user copies from a message: as it is where the shell leaves it
// so, else quoted; one that starts with '-' (which the command would take for an option) as ./-...
inline std::string shell_word(std::string_view s) {
  if (!s.empty() && s.front() == '-') return shell_word("./" + std::string(s));
  const bool plain = !s.empty() && s.find_first_not_of(kPlainWordCharacters) == std::string_view::npos;
  return plain ? std::string(s) : shell_quote(s);
}

}  // namespace granflow
