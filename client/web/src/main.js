import { create, toBinary, fromBinary } from "@bufbuild/protobuf";
import { ViewRequestSchema, SilhouetteDeltaSchema } from "ptsil-wire";
console.log(toBinary(ViewRequestSchema, create(ViewRequestSchema, { seq: 1n })), fromBinary, SilhouetteDeltaSchema);
