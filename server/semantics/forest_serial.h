// The semantic side's state in a snapshot (proto/persist.proto): the class table with its ids
// (merged-away ids kept as gaps, so that labels in the grids keep their meaning) and the
// forest's training examples. The forest itself is ForestModel::ToProto / FromProto.
#pragma once

#include <google/protobuf/repeated_field.h>

#include "common/status.h"
#include "proto/persist.pb.h"
#include "server/semantics/label_store.h"
#include "server/semantics/streaming_forest.h"

namespace paintbrush::semantics {

void ClassesToProto(const ClassTable& classes,
                    google::protobuf::RepeatedPtrField<proto::PersistedClass>* out);
// The table with the same ids, names and colours; INVALID_ARGUMENT for ids out of order or a
// name the table refuses.
Result<ClassTable> ClassesFromProto(
    const google::protobuf::RepeatedPtrField<proto::PersistedClass>& in, int max_classes);

void ExamplesToProto(const ExampleStore& store, proto::PersistedExamples* out);
// Adds the examples to `store`; INVALID_ARGUMENT when the lengths disagree or the feature size
// is not the store's (the store unchanged then).
Status ExamplesFromProto(const proto::PersistedExamples& in, ExampleStore* store);

}  // namespace paintbrush::semantics
