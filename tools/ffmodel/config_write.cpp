#include "tools/ffmodel/config_write.hpp"

#include "config/splice.hpp"
#include "config/yaml_dom.hpp"
#include "tools/ffmodel/cli.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>

namespace ff::ffmodel {

namespace {

std::string number_text(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 9);
  return std::string(buf, r.ptr);
}

config::Node parse_or_throw(const std::string& text, const std::string& file) {
  auto dom = config::parse_yaml(text, file);
  if (!dom.root) throw CliError(kExitRuntime, file + ": cannot re-parse the config while editing it");
  return std::move(*dom.root);
}

// Largest byte_end of any scalar inside node (0 if none).
std::size_t last_byte(const config::Node& n) {
  std::size_t e = n.is_scalar() ? n.byte_end : 0;
  for (const auto& me : n.entries) e = std::max({e, me.key.byte_end, last_byte(me.value)});
  for (const auto& it : n.items) e = std::max(e, last_byte(it));
  return e;
}

std::size_t offset_of(const std::string& text, int line, int col) {
  std::size_t at = 0;
  for (int l = 1; l < line; ++l) {
    at = text.find('\n', at);
    if (at == std::string::npos) return text.size();
    ++at;
  }
  return std::min(text.size(), at + static_cast<std::size_t>(std::max(col - 1, 0)));
}

// Inserts "key: value" into the mapping at path: a block mapping via config::add_key, a flow
// mapping by inserting ", key: value" before its closing brace.
std::string insert_key(const std::string& text, const std::string& file, const std::string& path,
                       const std::string& key, const std::string& value) {
  const config::Node root = parse_or_throw(text, file);
  if (auto t = config::add_key(text, root, path, key, value)) return *t;
  const config::Node* map = path.empty() ? &root : config::find_path(root, path);
  if (!map || !map->is_mapping()) throw CliError(kExitRuntime, file + ": cannot find '" + path + "' to add '" + key + "'");
  const std::size_t begin = offset_of(text, map->line, map->col);
  if (begin < text.size() && text[begin] == '{') {
    const std::size_t close = text.find('}', std::max(last_byte(*map), begin));
    if (close != std::string::npos) {
      std::string out = text;
      out.insert(close, (map->entries.empty() ? "" : ", ") + key + ": " + value);
      return out;
    }
  } else if (!map->entries.empty()) {
    // A block mapping whose last value is a block collection (e.g. friction.sets): a new line
    // after the line where the mapping's last scalar ends, at the keys' indentation.
    const config::Node& k0 = map->entries.front().key;
    const std::size_t kb = offset_of(text, k0.line, k0.col);
    const std::size_t lb0 = text.rfind('\n', kb == 0 ? 0 : kb - 1);
    const std::size_t lb = lb0 == std::string::npos ? 0 : lb0 + 1;
    const std::string lead = text.substr(lb, kb - lb);
    if (lead.find_first_not_of(' ') == std::string::npos) {
      std::size_t eol = text.find('\n', last_byte(*map));
      if (eol == std::string::npos) eol = text.size();
      std::string out = text;
      out.insert(eol, "\n" + lead + key + ": " + value);
      return out;
    }
  }
  throw CliError(kExitRuntime, file + ": cannot add '" + key + "' to '" + path + "' (layout not supported)");
}

// Appends an item to the sequence at path (block: a new "- item" line with the first
// item's indentation; flow: ", item" before the closing bracket).
std::string append_item(const std::string& text, const std::string& file, const std::string& path,
                        const std::string& item) {
  const config::Node root = parse_or_throw(text, file);
  const config::Node* seq = config::find_path(root, path);
  if (!seq || !seq->is_sequence()) throw CliError(kExitRuntime, file + ": '" + path + "' is not a list");
  const std::size_t begin = offset_of(text, seq->line, seq->col);
  if (begin < text.size() && text[begin] == '[') {
    const std::size_t close = text.find(']', std::max(last_byte(*seq), begin));
    if (close == std::string::npos) throw CliError(kExitRuntime, file + ": unterminated list at '" + path + "'");
    std::string out = text;
    out.insert(close, (seq->items.empty() ? "" : ", ") + item);
    return out;
  }
  if (seq->items.empty()) throw CliError(kExitRuntime, file + ": empty block list at '" + path + "'");
  const config::Node& first = seq->items.front();
  const std::size_t item_begin = offset_of(text, first.line, first.col);
  const std::size_t line_begin = text.rfind('\n', item_begin == 0 ? 0 : item_begin - 1);
  const std::size_t lb = line_begin == std::string::npos ? 0 : line_begin + 1;
  std::string prefix = text.substr(lb, item_begin - lb);  // "        - "
  for (char& c : prefix)
    if (c != ' ' && c != '-') c = ' ';
  std::size_t eol = text.find('\n', last_byte(seq->items.back()));
  if (eol == std::string::npos) eol = text.size();
  std::string out = text;
  out.insert(eol, "\n" + prefix + item);
  return out;
}

std::string set_text(const model::FrictionSet& s) {
  return "{temperature_C: " + number_text(s.temperature_C) + ", fc: " + number_text(s.fc) + ", fv: " +
         number_text(s.fv) + ", fb: " + number_text(s.fb) + ", ft: " + number_text(s.ft) + "}";
}

}  // namespace

std::string effect_flow_text(const model::EffectSpec& spec) {
  std::string s = "{effect: " + spec.effect;
  for (const auto& [k, v] : spec.params) s += ", " + k + ": " + number_text(v);
  return s + "}";
}

std::string apply_config_edit(const std::string& text_in, const std::string& file, const ConfigEdit& edit) {
  std::string text = text_in;
  // 1. In-place number edits (positions of the original text).
  {
    const config::Node root = parse_or_throw(text, file);
    std::vector<config::ScalarEdit> edits;
    auto set_number = [&](const std::string& path, double v) -> bool {
      const config::Node* n = config::find_path(root, path);
      if (!n) return false;
      if (!n->is_scalar() || n->style != config::ScalarStyle::plain)
        throw CliError(kExitRuntime, file + ": '" + path + "' is not a plain number");
      config::ScalarEdit e = config::number_edit(*n, v);
      e.new_text = number_text(v);
      edits.push_back(e);
      return true;
    };
    for (std::size_t j = 0; j < edit.joints.size(); ++j) {
      if (!edit.joints[j]) continue;
      const JointEdit& je = *edit.joints[j];
      const std::string jp = "joints[" + std::to_string(j) + "].friction";
      if (je.kt_joint_Nm_per_A) {
        const std::string kp = "joints[" + std::to_string(j) + "].drive.kt_joint_Nm_per_A";
        if (!set_number(kp, *je.kt_joint_Nm_per_A))
          throw CliError(kExitRuntime, file + ": '" + kp + "' is missing; cannot write " + number_text(*je.kt_joint_Nm_per_A));
      }
      if (je.sets && !je.replace_sets) {
        for (std::size_t k = 0; k < je.sets->size(); ++k) {
          const auto& s = (*je.sets)[k];
          const std::string sp = jp + ".sets[" + std::to_string(k) + "].";
          const std::pair<const char*, double> vals[] = {{"fc", s.fc}, {"fv", s.fv}, {"fb", s.fb}, {"ft", s.ft}};
          for (const auto& [name, v] : vals)
            if (!set_number(sp + name, v) && v != 0.0)
              throw CliError(kExitRuntime, file + ": '" + sp + name + "' is missing; cannot write " + number_text(v));
        }
      }
      const config::Node* effects = config::find_path(root, jp + ".effects");
      for (const auto& spec : je.effect_params) {
        if (!effects) break;
        for (std::size_t e = 0; e < effects->items.size(); ++e) {
          const config::Node* name = effects->items[e].find("effect");
          if (!name || name->value != spec.effect) continue;
          for (const auto& [k, v] : spec.params) {
            const std::string kp = jp + ".effects[" + std::to_string(e) + "]." + k;
            set_number(kp, v);  // absent (defaulted) keys are added below
          }
        }
      }
    }
    if (edit.payload) {
      set_number("payload.mass_kg", edit.payload->mass_kg);
      for (int c = 0; c < 3; ++c) set_number("payload.com_m[" + std::to_string(c) + "]", edit.payload->com_m[c]);
    }
    if (!config::edits_valid(text, edits)) throw CliError(kExitRuntime, file + ": overlapping edits");
    text = config::splice_scalars(text, edits);
  }
  // 2. Insertions (re-parsed after each, positions move).
  for (std::size_t j = 0; j < edit.joints.size(); ++j) {
    if (!edit.joints[j]) continue;
    const JointEdit& je = *edit.joints[j];
    const std::string jpath = "joints[" + std::to_string(j) + "]";
    const std::string jp = jpath + ".friction";
    // Defaulted effect parameters that now have a value.
    for (const auto& spec : je.effect_params) {
      const config::Node root = parse_or_throw(text, file);
      const config::Node* effects = config::find_path(root, jp + ".effects");
      if (!effects) break;
      for (std::size_t e = 0; e < effects->items.size(); ++e) {
        const config::Node* name = effects->items[e].find("effect");
        if (!name || name->value != spec.effect) continue;
        for (const auto& [k, v] : spec.params) {
          const config::Node r2 = parse_or_throw(text, file);
          const std::string ep = jp + ".effects[" + std::to_string(e) + "]";
          if (config::find_path(r2, ep + "." + k) == nullptr && v != 0.0) text = insert_key(text, file, ep, k, number_text(v));
        }
      }
    }
    if (je.sets && je.replace_sets) {
      const config::Node root = parse_or_throw(text, file);
      const config::Node* sets = config::find_path(root, jp + ".sets");
      std::string items;
      if (sets && sets->is_sequence() && !sets->items.empty()) {
        // Replace from the first item to the end of the last item's line.
        const std::size_t b = offset_of(text, sets->items.front().line, sets->items.front().col);
        const std::size_t last = last_byte(*sets);
        std::size_t close = text.find('}', last);
        const std::size_t eol = text.find('\n', last);
        if (close == std::string::npos || (eol != std::string::npos && close > eol)) close = last;
        else ++close;
        const std::size_t lb0 = text.rfind('\n', b == 0 ? 0 : b - 1);
        const std::size_t lb = lb0 == std::string::npos ? 0 : lb0 + 1;
        std::string prefix = text.substr(lb, b - lb);
        for (char& c : prefix)
          if (c != ' ' && c != '-') c = ' ';
        std::string repl;
        for (std::size_t k = 0; k < je.sets->size(); ++k)
          repl += (k ? "\n" + prefix : std::string()) + set_text((*je.sets)[k]);
        // A trailing comment of the old last line belongs to the old values: drop it.
        std::size_t end = close;
        if (eol != std::string::npos && text.find('#', close) < eol) end = eol;
        text = text.substr(0, b) + repl + text.substr(end);
      } else {
        std::string flow = "[";
        for (std::size_t k = 0; k < je.sets->size(); ++k) flow += (k ? ", " : "") + set_text((*je.sets)[k]);
        flow += "]";
        text = insert_key(text, file, jp, "sets", flow);
      }
    }
    if (je.add_effect) {
      const config::Node root = parse_or_throw(text, file);
      const std::string item = effect_flow_text(*je.add_effect);
      if (!config::find_path(root, jp)) {
        throw CliError(kExitRuntime, file + ": joint " + std::to_string(j + 1) +
                                         " has no friction section (effort_unit is required); add one first");
      }
      const config::Node* effects = config::find_path(root, jp + ".effects");
      if (effects && effects->is_sequence() && !effects->items.empty()) text = append_item(text, file, jp + ".effects", item);
      else if (effects) throw CliError(kExitRuntime, file + ": '" + jp + ".effects' is empty or not a list");
      else text = insert_key(text, file, jp, "effects", "[" + item + "]");
    }
  }
  if (edit.payload) {
    const config::Node root = parse_or_throw(text, file);
    if (!config::find_path(root, "payload")) {
      const auto& p = *edit.payload;
      text = insert_key(text, file, "", "payload",
                        "{mass_kg: " + number_text(p.mass_kg) + ", com_m: [" + number_text(p.com_m[0]) + ", " +
                            number_text(p.com_m[1]) + ", " + number_text(p.com_m[2]) + "]}");
    }
  }
  return text;
}

}  // namespace ff::ffmodel
