#pragma once
// The edit message (protocol/schemas/edit.schema.json) as JSON: decoding with the exact error
// messages clients see (protocol/examples/edits/expected_errors.json), and the journal's form.

#include <nlohmann/json.hpp>

#include "core/common/status.h"
#include "protocol/edit.h"

namespace flexi::protocol {

/// Decodes one edit, as a client sent it or as the journal kept it. kInvalidArgument naming the
/// field, checked in this order: the request id's form ("request: a request id is 1 to 64
/// bytes"), an object with a string "op" ("an edit is a JSON object with a string \"op\""), an
/// unknown op ("op: unknown op \"paint\""), undo / redo with fields ("undo takes no fields"), then
/// the op's ids, unknown fields ("unknown field \"opacity\" for op \"add_sticker\""), and each
/// field's type and range (mesh points through constraintFromJson, "constraint.mesh.bary: …").
Expected<Edit> editFromJson(const nlohmann::json& edit);

/// The sticker options of an object ("name", "mask", "mode", "dbuffer", "local_cull",
/// "cull_cos"; other fields are the caller's), with editFromJson's messages. The stored session
/// state reads its stickers with this too.
Expected<StickerOptions> stickerOptionsFromJson(const nlohmann::json& object);

/// The journal's form of an edit: what editFromJson reads back to an equal Edit, with exactly the
/// fields given ("mask": null for a cleared mask) and the request id. A number with an integral
/// value is written as an integer ([3, 4], not [3.0, 4.0]), as JavaScript writes it: the journal
/// then holds the text earlier servers stored (the message as parsed) for what the web client
/// sends; a message that spelled 3.0 is stored as 3, which reads back to the same double.
nlohmann::json toJson(const Edit& edit);

}  // namespace flexi::protocol
