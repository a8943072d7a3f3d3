#pragma once
// A journal written by the server before edits were typed (protocol/edit.h), one line per
// revision, and the history snapshot that server wrote after it: both captured from that code
// (EditHistory::prepare on JSON: its journal_json; toSnapshotJson) on a mesh of 100 vertices and
// 162 faces. Every op, a drag gesture of two moves, undo / redo, request ids, integral numbers as
// clients write them, and barycentric coordinates the parser renormalizes (again when only the
// image point of that constraint moves). Read by tests/protocol/edit_json_test.cpp (the journal
// form writes each line back) and tests/server/app/session_state_test.cpp (the lines replay to
// that snapshot).

#include <string>
#include <vector>

namespace flexi::test {

inline const std::vector<std::string> kEarlierJournal = {
    R"({"image":"photo-a","op":"add_sticker","request":"k0"})",
    R"({"cull_cos":0.25,"dbuffer":false,"image":"photo-b","local_cull":true,"mask":"mask-b","mode":"similarity","name":"back","op":"add_sticker"})",
    R"({"image":[120.5,64],"mesh":{"vertex":7},"op":"add_constraint","request":"k3j9x2.14","sticker":"s1"})",
    R"({"image":[40,61.5],"mesh":{"bary":[0.2,0.3,0.5],"face":17},"op":"add_constraint","sticker":"s1"})",
    R"({"image":[10.25,3],"mesh":{"bary":[0.1,0.7,0.2000000001],"face":5},"op":"add_constraint","sticker":"s2"})",
    R"({"constraint":"c3","drag":"d7","image":[300.5,91],"op":"move_constraint","sticker":"s1"})",
    R"({"constraint":"c3","drag":"d7","image":[301.125,92.5],"op":"move_constraint","sticker":"s1"})",
    R"({"constraint":"c5","image":[11,4],"op":"move_constraint","sticker":"s2"})",
    R"({"constraint":"c4","mesh":{"bary":[0,0.5,0.5],"face":9},"op":"move_constraint","sticker":"s1"})",
    R"({"op":"undo","request":"u1"})",
    R"({"op":"redo"})",
    R"({"cull_cos":-1,"mask":null,"mode":"global-perspective","op":"update_sticker","sticker":"s2"})",
    R"({"index":0,"op":"move_sticker","sticker":"s2"})",
    R"({"constraint":"c4","op":"delete_constraint","sticker":"s1"})",
    R"({"op":"remove_sticker","sticker":"s1"})",
};

inline const std::string kEarlierJournalSnapshot =
    R"({"constraints":[{"id":"c3","image":[120.5,64.0],"mesh":{"vertex":7}},{"id":"c4","image":[40.0,61.5],"mesh":{"bary":[0.2,0.3,0.5],"face":17}},{"id":"c5","image":[10.25,3.0],"mesh":{"bary":[0.09999999999,0.69999999993,0.20000000008],"face":5}},{"id":"c3","image":[301.125,92.5],"mesh":{"vertex":7}},{"id":"c5","image":[11.0,4.0],"mesh":{"bary":[0.09999999999000002,0.6999999999300001,0.20000000008000002],"face":5}},{"id":"c4","image":[40.0,61.5],"mesh":{"bary":[0.0,0.5,0.5],"face":9}}],"cursor":12,"merge_key":"","requests":[["k0",1,"s1"],["k3j9x2.14",3,"c3"],["u1",10,""]],"revision":15,"states":[{"next_id":1,"stickers":[]},{"next_id":2,"stickers":[0]},{"next_id":3,"stickers":[0,1]},{"next_id":4,"stickers":[2,1]},{"next_id":5,"stickers":[3,1]},{"next_id":6,"stickers":[3,4]},{"next_id":6,"stickers":[5,4]},{"next_id":6,"stickers":[5,6]},{"next_id":6,"stickers":[7,6]},{"next_id":6,"stickers":[7,8]},{"next_id":6,"stickers":[8,7]},{"next_id":6,"stickers":[8,9]},{"next_id":6,"stickers":[8]}],"stickers":[{"constraints":[],"cull_cos":0.1,"dbuffer":true,"id":"s1","image":"photo-a","local_cull":true,"mask":null,"mode":"auto","name":"Sticker 1"},{"constraints":[],"cull_cos":0.25,"dbuffer":false,"id":"s2","image":"photo-b","local_cull":true,"mask":"mask-b","mode":"similarity","name":"back"},{"constraints":[0],"cull_cos":0.1,"dbuffer":true,"id":"s1","image":"photo-a","local_cull":true,"mask":null,"mode":"auto","name":"Sticker 1"},{"constraints":[0,1],"cull_cos":0.1,"dbuffer":true,"id":"s1","image":"photo-a","local_cull":true,"mask":null,"mode":"auto","name":"Sticker 1"},{"constraints":[2],"cull_cos":0.25,"dbuffer":false,"id":"s2","image":"photo-b","local_cull":true,"mask":"mask-b","mode":"similarity","name":"back"},{"constraints":[3,1],"cull_cos":0.1,"dbuffer":true,"id":"s1","image":"photo-a","local_cull":true,"mask":null,"mode":"auto","name":"Sticker 1"},{"constraints":[4],"cull_cos":0.25,"dbuffer":false,"id":"s2","image":"photo-b","local_cull":true,"mask":"mask-b","mode":"similarity","name":"back"},{"constraints":[3,5],"cull_cos":0.1,"dbuffer":true,"id":"s1","image":"photo-a","local_cull":true,"mask":null,"mode":"auto","name":"Sticker 1"},{"constraints":[4],"cull_cos":-1.0,"dbuffer":false,"id":"s2","image":"photo-b","local_cull":true,"mask":null,"mode":"global-perspective","name":"back"},{"constraints":[3],"cull_cos":0.1,"dbuffer":true,"id":"s1","image":"photo-a","local_cull":true,"mask":null,"mode":"auto","name":"Sticker 1"}],"v":1})";

}  // namespace flexi::test
