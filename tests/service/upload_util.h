#pragma once

// An upload held open by a test: the Ingest stream's header sent, nothing more.

#include <cstdint>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "ptsil/v1/ptsil.grpc.pb.h"

namespace ptsil::testing {

/// An Ingest stream on its own channel that sends only a header (`name`, `expected_points`) and
/// then waits: an upload in flight until Cancel() (or the destructor).
class HeaderOnlyUpload {
 public:
  HeaderOnlyUpload(const std::string& target, const std::string& name,
                   std::uint64_t expected_points = 0)
      : stub_(v1::Silhouettes::NewStub(
            grpc::CreateChannel(target, grpc::InsecureChannelCredentials()))) {
    writer_ = stub_->Ingest(&context_, &response_);
    v1::IngestRequest header;
    header.mutable_header()->set_name(name);
    header.mutable_header()->set_expected_points(expected_points);
    sent_ = writer_->Write(header);
  }
  ~HeaderOnlyUpload() { Cancel(); }
  HeaderOnlyUpload(const HeaderOnlyUpload&) = delete;
  HeaderOnlyUpload& operator=(const HeaderOnlyUpload&) = delete;
  /// Whether the header was sent.
  bool sent() const { return sent_; }
  /// Cancels the call and waits for its end.
  void Cancel() {
    if (!writer_) return;
    context_.TryCancel();
    writer_->Finish();
    writer_.reset();
  }

 private:
  std::unique_ptr<v1::Silhouettes::Stub> stub_;
  grpc::ClientContext context_;
  v1::IngestResponse response_;
  std::unique_ptr<grpc::ClientWriter<v1::IngestRequest>> writer_;
  bool sent_ = false;
};

}  // namespace ptsil::testing
