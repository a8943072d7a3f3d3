#include "core/common/json_parse.h"

#include <string>
#include <utility>
#include <vector>

namespace flexi {

namespace {

using nlohmann::json;

// Builds the document like nlohmann's own DOM parser (a stack of the containers being filled),
// but refuses depth beyond the limit and duplicate keys before they exist in the tree.
class BoundedDomBuilder {
 public:
  BoundedDomBuilder(json& root, const JsonParseOptions& options) : root_(root), options_(options) {}

  bool null() { return value(nullptr); }
  bool boolean(bool v) { return value(v); }
  bool number_integer(json::number_integer_t v) { return value(v); }
  bool number_unsigned(json::number_unsigned_t v) { return value(v); }
  bool number_float(json::number_float_t v, const json::string_t&) { return value(v); }
  bool string(json::string_t& v) { return value(std::move(v)); }
  bool binary(json::binary_t& v) { return value(json::binary(std::move(v))); }

  bool start_object(std::size_t) { return open(json::value_t::object); }
  bool start_array(std::size_t) { return open(json::value_t::array); }
  bool end_object() { return close(); }
  bool end_array() { return close(); }

  bool key(json::string_t& k) {
    json& object = *stack_.back();
    if (options_.reject_duplicate_keys && object.contains(k)) {
      error_ = parseError("duplicate key \"" + printable(k) + "\" in a JSON object");
      return false;
    }
    slot_ = &object[k];
    return true;
  }

  bool parse_error(std::size_t position, const std::string&, const nlohmann::detail::exception& e) {
    // nlohmann's message already says where ("syntax error while parsing value - ... at line 1,
    // column 5"); the byte offset is what the caller can act on.
    std::string what = e.what();
    if (const size_t colon = what.find("] "); colon != std::string::npos) what = what.substr(colon + 2);
    error_ = parseError("not valid JSON at byte " + std::to_string(position) + ": " + what);
    return false;
  }

  const Status& error() const { return error_; }

 private:
  // Places a finished value where the document expects it now; returns its address.
  template <typename V>
  json* place(V&& v) {
    if (stack_.empty()) {
      root_ = json(std::forward<V>(v));
      return &root_;
    }
    json& parent = *stack_.back();
    if (parent.is_array()) {
      auto& array = parent.get_ref<json::array_t&>();
      array.emplace_back(std::forward<V>(v));
      return &array.back();
    }
    *slot_ = json(std::forward<V>(v));
    return slot_;
  }

  template <typename V>
  bool value(V&& v) {
    place(std::forward<V>(v));
    return true;
  }

  bool open(json::value_t type) {
    if (static_cast<int>(stack_.size()) >= options_.max_depth) {
      error_ = parseError("JSON nested deeper than " + std::to_string(options_.max_depth) + " levels");
      return false;
    }
    stack_.push_back(place(type));
    return true;
  }

  bool close() {
    stack_.pop_back();
    return true;
  }

  // A key for a message: at most 64 bytes, control characters as '?'.
  static std::string printable(const std::string& k) {
    std::string out = k.substr(0, 64);
    for (char& c : out)
      if (static_cast<unsigned char>(c) < 0x20 || c == '"' || c == '\\') c = '?';
    if (k.size() > 64) out += "...";
    return out;
  }

  json& root_;
  const JsonParseOptions& options_;
  std::vector<json*> stack_;  // the containers being filled, innermost last
  json* slot_ = nullptr;      // the object member the next value goes to
  Status error_;
};

}  // namespace

Expected<json> parseJson(std::string_view text, const JsonParseOptions& options) {
  json root;
  BoundedDomBuilder builder(root, options);
  bool ok = false;
  try {
    ok = json::sax_parse(text.begin(), text.end(), &builder, json::input_format_t::json, /*strict=*/true);
  } catch (const json::exception& e) {  // defensive: the SAX path reports through parse_error
    return parseError(std::string("not valid JSON: ") + e.what());
  }
  if (!ok) {
    if (!builder.error().isOk()) return builder.error();
    return parseError("not valid JSON");
  }
  return root;
}

}  // namespace flexi
