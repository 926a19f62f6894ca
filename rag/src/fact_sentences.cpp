// Facts from sentences (fact_extraction_internal.hpp split_sentences, parse_sentence): "X has a
// relative permittivity of about 5 to 7", "the permittivity of X is 2.3", "X (ε_r ≈ 3.0)", "X, a
// ceramic, has ...", "X is a good conductor".
#include "fact_extraction_internal.hpp"

#include <algorithm>
#include <string>

namespace llmaterial::rag::detail {

namespace {

constexpr std::string_view lead_words[] = {
    "in", "at", "for", "with", "on", "by", "from", "unlike", "like", "as", "however", "thus", "so", "also",
    "therefore", "typically", "usually", "general", "whereas", "while", "but", "if", "when", "because",
    "although", "since", "where", "then"};

bool is_abbreviation_before(std::string_view lower, std::size_t dot) {
  static constexpr std::string_view abbr[] = {"e.g", "i.e", "et al", "fig", "approx", "vs",
                                                         "eq", "no", "ref", "cf", "resp", "ca"};
  for (auto a : abbr)
    if (dot >= a.size() && lower.substr(dot - a.size(), a.size()) == a &&
        (dot == a.size() || !is_alpha(lower[dot - a.size() - 1])))
      return true;
  return false;
}

struct keyword {
  std::string_view text;
  bool apparent;
};

constexpr keyword eps_keywords[] = {
    {"relative dielectric constant", false}, {"apparent relative permittivity", true},
    {"apparent permittivity", true},         {"relative permittivity", false},
    {"dielectric constant", false},          {"permittivity", false},
    {"eps_app", true},                       {"eps_r", false},
    {"epsr", false},                         {"epsilon", false},
    {"eps'", false},                         {"eps", false},
};

// Keyword at position i of `lower` (word-bounded); returns its length or 0.
std::size_t keyword_at(std::string_view lower, std::size_t i, bool& apparent) {
  if (i > 0 && (is_alpha(lower[i - 1]) || lower[i - 1] == '_')) return 0;
  for (const auto& k : eps_keywords) {
    if (lower.compare(i, k.text.size(), k.text) != 0) continue;
    const std::size_t e = i + k.text.size();
    if (k.text == "eps" || k.text == "eps'") {
      // ε″ is the loss factor, not a permittivity value
      if (lower.compare(i, 5, "eps''") == 0 || lower.compare(i, 4, "eps\"") == 0) return 0;
    }
    if (e < lower.size() && (is_alpha(lower[e]) || (k.text.back() != '\'' && lower[e] == '_' && k.text == "eps")))
      continue;
    if (k.text == "eps" && e < lower.size() && lower[e] == '_') continue;
    apparent = k.apparent;
    return k.text.size();
  }
  return 0;
}

bool is_filler(std::string_view w) {
  static constexpr std::string_view fillers[] = {
      "of", "is", "are", "was", "were", "about", "around", "approximately", "approx", "roughly", "near",
      "nearly", "close", "to", "between", "from", "typically", "only", "just", "r", "value", "in", "the",
      "range", "a", "an", "some", "equals", "measured", "nominally"};
  return std::find(std::begin(fillers), std::end(fillers), w) != std::end(fillers);
}

// The value that follows a keyword, allowing fillers ("of about", "is", "=", "~", "between") and
// frequency phrases ("at 60 GHz"). Returns nothing when anything else comes first.
std::optional<parsed_value> value_after_keyword(std::string_view lower, std::size_t i, std::size_t end) {
  const std::size_t limit = std::min(end, i + 60);
  while (i < limit) {
    const char c = lower[i];
    if (c == ' ' || c == '=' || c == '~' || c == ':' || c == ',' || c == '\'' || c == '(' || c == '_') {
      ++i;
      continue;
    }
    if (number_can_start(lower, i)) {
      auto v = value_at(lower.substr(0, end), i, false);
      if (!v) {
        // "at 60 GHz" and other unit-carrying numbers: skip them and go on
        auto n = read_number(lower, i);
        if (n && unit_follows(lower, n->end)) {
          std::size_t j = n->end;
          while (j < limit && lower[j] == ' ') ++j;
          while (j < limit && (is_alpha(lower[j]) || lower[j] == '/')) ++j;
          i = j;
          continue;
        }
        return std::nullopt;
      }
      return v;
    }
    if (is_alpha(c)) {
      std::size_t j = i;
      while (j < limit && (is_alpha(lower[j]) || lower[j] == '_')) ++j;
      const std::string_view w = lower.substr(i, j - i);
      bool ap = false;
      if (is_filler(w) || w == "at" || keyword_at(lower, i, ap) > 0 || w == "ghz") {
        i = j;
        continue;
      }
      return std::nullopt;
    }
    return std::nullopt;
  }
  return std::nullopt;
}

struct subject {
  std::vector<std::string> names;
  std::string category;  // from an appositive ", a ceramic,"
};

bool clean_part(std::string_view lower_part) {
  const auto ws = words_of(lower_part);
  if (ws.empty() || ws.size() > 5) return false;
  if (is_digit(ws.front().front())) return false;
  for (auto w : ws)
    if (is_reject_word(w)) return false;
  static constexpr std::string_view trailing[] = {"with", "of", "to", "for", "by", "in", "on", "at",
                                                  "from", "as", "than", "is", "are", "and", "or"};
  if (std::find(std::begin(trailing), std::end(trailing), ws.back()) != std::end(trailing)) return false;
  return true;
}

// Names in [b, e) of the folded sentence, split on ", " and " and ".
subject names_in(const folded& f, std::size_t b, std::size_t e) {
  subject s;
  std::string_view lower = std::string_view(f.lower).substr(b, e - b);
  std::string_view plain = std::string_view(f.plain).substr(b, e - b);
  // appositive at the end: "zirconia (zro2), a ceramic,"
  {
    std::string_view t = lower;
    std::size_t tl = t.size();
    while (tl > 0 && (t[tl - 1] == ' ' || t[tl - 1] == ',')) --tl;
    const std::size_t comma = t.substr(0, tl).rfind(',');
    if (comma != std::string_view::npos) {
      std::string_view app = trim(t.substr(comma + 1, tl - comma - 1));
      if (app.rfind("a ", 0) == 0 || app.rfind("an ", 0) == 0 || app.rfind("the ", 0) == 0) {
        const std::string cat = category_from_text(app);
        if (!cat.empty()) {
          s.category = cat;
          lower = lower.substr(0, comma);
          plain = plain.substr(0, comma);
        }
      }
    }
  }
  // Split into parts on commas, semicolons, " and ", " or ", "&"
  std::vector<std::pair<std::size_t, std::size_t>> parts;
  std::size_t start = 0;
  int depth = 0;
  for (std::size_t i = 0; i <= lower.size(); ++i) {
    if (i < lower.size() && lower[i] == '(') ++depth;
    if (i < lower.size() && lower[i] == ')' && depth > 0) --depth;
    bool cut = i == lower.size();
    std::size_t skip = 1;
    if (!cut && depth == 0) {
      if (lower[i] == ',' || lower[i] == '&' || lower[i] == '/') cut = true;
      else if (lower.compare(i, 5, " and ") == 0) {
        cut = true;
        skip = 5;
      } else if (lower.compare(i, 4, " or ") == 0) {
        cut = true;
        skip = 4;
      }
    }
    if (cut) {
      parts.emplace_back(start, i);
      start = i + skip;
      i = start - 1;
    }
  }
  std::vector<std::string> good;
  bool all_clean = true;
  for (auto [pb, pe] : parts) {
    // "human skin (biological)": a category in the parenthetical
    if (s.category.empty()) {
      const std::string_view part = lower.substr(pb, pe - pb);
      const std::size_t open = part.find('('), close = part.find(')');
      if (open != std::string_view::npos && close != std::string_view::npos && close > open) {
        const std::string_view inner = trim(part.substr(open + 1, close - open - 1));
        if (words_of(inner).size() == 1) s.category = category_from_text(inner);
        else if (const std::size_t c = find_word(inner, "category"); c != std::string_view::npos) {
          const auto ws = words_of(inner.substr(c + 8));
          if (!ws.empty()) s.category = category_from_text(ws.front());
        }
      }
    }
    const std::string name = clean_name(plain.substr(pb, pe - pb));
    std::string key = material_key(name);
    const auto ws = words_of(key);
    if (ws.size() == 2 && ws.front() == "category") {  // "water, category liquid"
      if (s.category.empty()) s.category = category_from_text(ws.back());
      continue;
    }
    if (!ws.empty() && std::find(std::begin(lead_words), std::end(lead_words), ws.front()) != std::end(lead_words)) continue;
    if (key.empty()) continue;
    if (!clean_part(key)) {
      all_clean = false;
      good.clear();
      continue;
    }
    // drop leading determiners from the shown name too
    std::string shown = name;
    for (std::string_view art : {"the ", "The ", "a ", "A ", "an ", "An ", "both ", "Both ", "all ", "All "})
      if (shown.rfind(art, 0) == 0) shown = shown.substr(art.size());
    good.push_back(shown);
  }
  (void)all_clean;
  s.names = std::move(good);
  return s;
}

// Where the subject before position `pos` starts: after the last clause boundary.
std::size_t clause_start(const folded& f, std::size_t sb, std::size_t pos) {
  std::size_t b = sb;
  int depth = 0;
  for (std::size_t i = pos; i > sb; --i) {
    const char c = f.lower[i - 1];
    if (c == ')') ++depth;
    if (c == '(') {
      if (depth == 0) {
        b = i;
        break;
      }
      --depth;
    }
    if (depth > 0) continue;
    if (c == ';' || c == ':' || c == '\n') {
      b = i;
      break;
    }
    if (c == '>' && i >= 2 && f.lower[i - 2] == '-') {
      b = i;
      break;
    }
  }
  // skip list markers "- ", "* ", "1. "
  while (b < pos && (f.lower[b] == ' ' || f.lower[b] == '-' || f.lower[b] == '*')) ++b;
  {
    std::size_t k = b;
    while (k < pos && is_digit(f.lower[k])) ++k;
    if (k > b && k < pos && (f.lower[k] == '.' || f.lower[k] == ')')) b = k + 1;
  }
  return b;
}

// Trailing words of [b, e) that sit between a subject and a keyword ("has a", "have an average").
// Returns the new end of the subject, or npos when no linking verb is found.
std::size_t strip_verb(std::string_view lower, std::size_t b, std::size_t e) {
  static constexpr std::string_view skip_words[] = {
      "a", "an", "the", "relative", "typical", "nominal", "average", "real", "complex", "effective",
      "apparent", "low", "high", "very", "mean", "bulk", "static"};
  static constexpr std::string_view verbs[] = {"has", "have", "had", "with", "shows", "show",
                                                          "exhibits", "exhibit", "possesses", "possess",
                                                          "reads", "read", "having"};
  std::size_t end = e;
  for (int guard = 0; guard < 8; ++guard) {
    while (end > b && lower[end - 1] == ' ') --end;
    std::size_t w0 = end;
    while (w0 > b && (is_alpha(lower[w0 - 1]) || lower[w0 - 1] == '_')) --w0;
    if (w0 == end) return std::string_view::npos;
    const std::string_view w = lower.substr(w0, end - w0);
    if (w == "as") {  // "reads as", "read as"
      end = w0;
      continue;
    }
    if (std::find(std::begin(verbs), std::end(verbs), w) != std::end(verbs)) return w0;
    if (std::find(std::begin(skip_words), std::end(skip_words), w) != std::end(skip_words)) {
      if (w == "static") return std::string_view::npos;  // the DC value, not the 60 GHz one
      end = w0;
      continue;
    }
    return std::string_view::npos;
  }
  return std::string_view::npos;
}

void add_sentence_fact(std::vector<material_fact>& out, const subject& subj, const material_fact& proto) {
  for (const auto& n : subj.names) {
    material_fact f = proto;
    f.material = n;
    f.key = material_key(n);
    if (f.key.empty()) continue;
    // An explicit category ("X, a ceramic,") first, then a category word in the name ("soda-lime
    // glass"), then the section heading's category carried in the prototype.
    if (!subj.category.empty()) f.category = subj.category;
    else if (const std::string c = category_from_name(f.key); !c.empty()) f.category = c;
    out.push_back(std::move(f));
  }
}

}  // namespace

void split_sentences(const folded& f, std::size_t begin, std::size_t end, std::vector<sentence>& out) {
  std::size_t start = begin;
  for (std::size_t i = begin; i < end; ++i) {
    const char c = f.lower[i];
    bool cut = false;
    std::size_t next = i + 1;
    if (c == ';') cut = true;
    else if ((c == '.' || c == '?' || c == '!') && (i + 1 >= end || f.lower[i + 1] == ' ' || f.lower[i + 1] == '\n')) {
      cut = !is_abbreviation_before(f.lower, i);
      // "1. " list numbers at the start of a sentence are not sentences
    }
    if (cut) {
      if (i > start) out.push_back({start, i});
      start = next;
    }
  }
  if (end > start) out.push_back({start, end});
}

void parse_sentence(const folded& f, sentence s, const std::string& context_category, std::size_t hit_index,
                    std::string& last_subject, std::vector<material_fact>& out) {
  const std::string_view lower = std::string_view(f.lower).substr(0, s.end);
  const std::string_view sent_lower = lower.substr(s.begin);
  material_fact proto;
  proto.hit = hit_index;
  proto.uncertain = marks_uncertain(sent_lower);
  proto.thin_wall_example = names_a_wall(sent_lower);
  proto.evidence = shorten(f.quote(s.begin, s.end), 300);
  proto.offset = f.origin(s.begin);

  // Category stated for the subject in the same sentence: "X is a ceramic", ", a ceramic,".
  std::string sentence_category;
  bool any_fact = false;

  // --- permittivity statements
  std::size_t consumed = s.begin;
  for (std::size_t i = s.begin; i < s.end; ++i) {
    if (i < consumed) continue;
    bool apparent = false;
    const std::size_t klen = keyword_at(lower, i, apparent);
    if (klen == 0) continue;
    const std::size_t k0 = i, k1 = i + klen;
    {
      // "the static permittivity", "the DC permittivity": not the 60 GHz value
      std::size_t b = k0;
      while (b > s.begin && lower[b - 1] == ' ') --b;
      std::size_t w = b;
      while (w > s.begin && is_alpha(lower[w - 1])) --w;
      const std::string_view prev = lower.substr(w, b - w);
      if (prev == "static" || prev == "dc" || prev == "low-frequency") {
        consumed = k1;
        continue;
      }
    }
    if (!apparent) {
      const std::size_t look = k0 >= s.begin + 12 ? k0 - 12 : s.begin;
      if (contains(lower.substr(look, k0 - look), "apparent")) apparent = true;
    }
    subject subj;
    std::optional<parsed_value> value;
    // (a) "permittivity of X is V"
    {
      std::size_t j = k1;
      while (j < s.end && lower[j] == ' ') ++j;
      // skip an inline symbol: "permittivity eps_r of"
      bool ap = false;
      if (std::size_t kl = keyword_at(lower, j, ap); kl > 0) {
        j += kl;
        while (j < s.end && lower[j] == ' ') ++j;
      }
      if (lower.compare(j, 3, "of ") == 0) {
        const std::size_t np0 = j + 3;
        static constexpr std::string_view links[] = {" is ", " are ", " = ", " ~ ", ": ", " equals ",
                                                                " lies ", " ranges ", " was ", " were ", " reaches "};
        std::size_t best = std::string_view::npos, best_len = 0;
        for (auto l : links) {
          const std::size_t p = lower.find(l, np0);
          if (p != std::string_view::npos && p < s.end && p < np0 + 60 && p < best) {
            best = p;
            best_len = l.size();
          }
        }
        if (best != std::string_view::npos && best > np0 && number_can_start(lower, np0) == false) {
          value = value_after_keyword(lower, best + best_len - 1, s.end);
          if (value) subj = names_in(f, np0, best);
        }
      }
    }
    // (d) "its relative permittivity is V" → the previous sentence's subject
    if (!value) {
      std::size_t b = k0;
      while (b > s.begin && lower[b - 1] == ' ') --b;
      const bool its = b >= s.begin + 3 && lower.substr(b - 3, 3) == "its" && (b - 3 == s.begin || !is_alpha(lower[b - 4]));
      // "its relative / complex / measured / dielectric ... permittivity"
      bool its_rel = false;
      if (!its) {
        std::size_t w = b;
        for (int n = 0; n < 2 && !its_rel; ++n) {
          std::size_t w0 = w;
          while (w0 > s.begin && is_alpha(lower[w0 - 1])) --w0;
          const std::string_view adj = lower.substr(w0, w - w0);
          if (adj != "relative" && adj != "complex" && adj != "measured" && adj != "effective" && adj != "bulk")
            break;
          w = w0;
          while (w > s.begin && lower[w - 1] == ' ') --w;
          its_rel = w >= s.begin + 3 && lower.substr(w - 3, 3) == "its" && (w - 3 == s.begin || !is_alpha(lower[w - 4]));
        }
      }
      if ((its || its_rel) && !last_subject.empty()) {
        auto v = value_after_keyword(lower, k1, s.end);
        if (v) {
          value = v;
          subj.names = {last_subject};
          // and the category stated for it earlier ("Yttria is a ceramic. Its ...")
          const std::string key = material_key(last_subject);
          for (auto it = out.rbegin(); it != out.rend(); ++it)
            if (it->key == key && !it->category.empty()) {
              subj.category = it->category;
              break;
            }
        }
      }
    }
    // (b) "X (eps_r ~ 3.0)" and (c) "X has a relative permittivity of about 5 to 7"
    if (!value) {
      auto v = value_after_keyword(lower, k1, s.end);
      if (v) {
        // inside an open parenthesis?
        std::size_t open = std::string_view::npos;
        int depth = 0;
        for (std::size_t p = k0; p > s.begin; --p) {
          const char c = lower[p - 1];
          if (c == ')') ++depth;
          else if (c == '(') {
            if (depth == 0) {
              open = p - 1;
              break;
            }
            --depth;
          }
        }
        bool close_paren = false;
        if (open != std::string_view::npos) {
          // "(eps_r ~ 3.0)", "(apparent eps_r ~ 30)": only a qualifier between "(" and the keyword
          const std::string_view between = trim(lower.substr(open + 1, k0 - open - 1));
          close_paren = between.empty() || between == "apparent" || between == "relative" || between == "bulk";
        }
        if (open != std::string_view::npos && open > s.begin && !close_paren) {
          value.reset();  // inside a parenthetical remark that is not about the word before it
        } else if (open != std::string_view::npos && open > s.begin) {
          // the words right before "(" back to a boundary or a verb/preposition
          std::size_t e = open;
          while (e > s.begin && lower[e - 1] == ' ') --e;
          std::size_t b = clause_start(f, s.begin, e);
          // cut after the last verb/preposition
          static constexpr std::string_view cutters[] = {
              " is ", " are ", " has ", " have ", " to ", " of ", " for ", " with ", " by ", " in ", " on ",
              " at ", " from ", " than ", " as ", " like ", " reads ", " gives ", " -> ", " was ", " fits ",
              " see "};
          for (auto c : cutters) {
            const std::size_t p = lower.substr(0, e).rfind(c);
            if (p != std::string_view::npos && p + c.size() > b && p >= b) b = p + c.size();
          }
          const auto ws = words_of(lower.substr(b, e - b));
          if (!ws.empty() && ws.size() <= 4) {
            subj = names_in(f, b, e);
            value = v;
            // "X (eps ~ 8 - j11, category biological)"
            const std::size_t close = lower.find(')', k0);
            if (subj.category.empty() && close != std::string_view::npos && close < s.end) {
              const std::string_view inner = lower.substr(open + 1, close - open - 1);
              if (const std::size_t c = find_word(inner, "category"); c != std::string_view::npos) {
                const auto cw = words_of(inner.substr(c + 8));
                if (!cw.empty()) subj.category = category_from_text(cw.front());
              }
            }
          }
        } else {
          const std::size_t cs = clause_start(f, s.begin, k0);
          const std::size_t verb = strip_verb(lower, cs, k0);
          if (verb != std::string_view::npos && verb > cs) {
            subj = names_in(f, cs, verb);
            value = v;
          }
        }
      }
    }
    if (!value || subj.names.empty()) continue;
    material_fact fact = proto;
    if (apparent) fact.apparent = value->range;
    else fact.eps = value->range;
    // "... with a low loss tangent of about 0.001", "tan delta 0.01"
    for (std::string_view marker : {"loss tangent", "tan delta"}) {
      const std::size_t p = sent_lower.find(marker);
      if (p == std::string_view::npos || fact.tan_delta) continue;
      const std::size_t abs_p = s.begin + p + marker.size();
      if (auto t = value_after_keyword(lower, abs_p, s.end); t && t->range.hi < 1.0) fact.tan_delta = t->range;
    }
    if (value->imag) fact.eps_imag = value_range{*value->imag, *value->imag};
    if (fact.eps && fact.eps->lo < 1.0) continue;  // not a relative permittivity
    if (fact.apparent && fact.apparent->lo < 1.0) continue;
    if (subj.category.empty()) subj.category = sentence_category;
    if (fact.category.empty()) fact.category = context_category;  // the section heading's category
    add_sentence_fact(out, subj, fact);
    last_subject = subj.names.front();
    consumed = value->end;
    any_fact = true;
  }

  // --- conductor statements: "X is a (good) conductor", "X are metals"
  static constexpr std::string_view links[] = {" is ", " are ", " behaves as ", " behave as "};
  for (auto l : links) {
    for (std::size_t p = lower.find(l, s.begin); p != std::string_view::npos && p < s.end;
         p = lower.find(l, p + 1)) {
      std::size_t q = p + l.size();
      bool negated = false;
      if (lower.compare(q, 4, "not ") == 0) negated = true;
      static constexpr std::string_view adj[] = {"a ", "an ", "the ", "good ", "excellent ",
                                                            "perfect ", "electric ", "electrical ", "very ",
                                                            "highly ", "strong ", "near-perfect "};
      for (bool again = true; again;) {
        again = false;
        for (auto a : adj)
          if (lower.compare(q, a.size(), a) == 0) {
            q += a.size();
            again = true;
          }
      }
      bool conductor = false;
      std::string category;
      if (lower.compare(q, 9, "conductor") == 0 && (q + 9 >= s.end || (lower[q + 9] != '-' && lower[q + 9] != '_'))) {
        conductor = true;
        category = "metal";
      } else if (lower.compare(q, 5, "metal") == 0 && (q + 5 >= s.end || !is_alpha(lower[q + 5]) ||
                                                       lower.compare(q, 6, "metals") == 0 ||
                                                       lower.compare(q, 8, "metallic") == 0)) {
        conductor = true;
        category = "metal";
      } else {
        // "X is a (dense technical) ceramic" (category only): a category word, after at most three
        // other words, that ends the clause.
        std::size_t w0 = q;
        for (int nwords = 0; nwords < 4 && w0 < s.end; ++nwords) {
          std::size_t e = w0;
          while (e < s.end && (is_alpha(lower[e]) || lower[e] == '-')) ++e;
          if (e == w0) break;
          const std::string_view cat = category_of_word(lower.substr(w0, e - w0));
          const bool ends_clause = category_word_ends_noun_phrase(lower, e, s.end);
          if (!cat.empty()) {
            if (ends_clause) category = std::string(cat);
            break;
          }
          if (e >= s.end || lower[e] != ' ') break;
          w0 = e + 1;
        }
      }
      if (negated || category.empty()) continue;
      const std::size_t cs = clause_start(f, s.begin, p);
      subject subj = names_in(f, cs, p);
      if (subj.names.empty()) continue;
      if (conductor) {
        material_fact fact = proto;
        fact.conductor = true;
        fact.category = "metal";
        add_sentence_fact(out, subj, fact);
        any_fact = true;
      } else {
        sentence_category = category;
        material_fact fact = proto;
        fact.category = category;
        add_sentence_fact(out, subj, fact);
        // give the category to facts of this sentence that have none
        for (auto& o : out)
          if (o.hit == hit_index && o.category.empty() && o.evidence == proto.evidence) o.category = category;
      }
      last_subject = subj.names.front();
    }
  }
  (void)any_fact;
}

}  // namespace llmaterial::rag::detail
